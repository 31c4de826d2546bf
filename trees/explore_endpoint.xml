<?xml version="1.0" encoding="UTF-8"?>
<!--
  The seed's Algorithm 2 for one endpoint (cabletouch). Ports: endpoint (EndpointTask), plane (Plane).
  touch_attempts is filled by the builder from the configuration (1 + touch_retries).
  Whatever ends the exploration (success, failure, preemption), Scoped runs Retract.
-->
<root BTCPP_format="4" main_tree_to_execute="ExploreEndpoint">
  <BehaviorTree ID="ExploreEndpoint" endpoint="{endpoint}" plane="{plane}" touch_attempts="3">
    <Scoped name="ExploreScope">
      <Sequence name="Explore">
        <BeginExploration name="Begin" endpoint="{endpoint}" plane="{plane}" state="{state}"/>
        <Retry name="ExplorationLoop" num_failures="100000">
          <Fallback name="StepUnlessDone">
            <ExplorationFinished name="AlreadyDone" state="{state}"/>
            <Sequence name="ExplorationStep">
              <ComputeExplorationPoint name="ComputeExplorationPoint" state="{state}"/>
              <Fallback name="ProbeOrSkip">
                <Sequence name="Probe">
                  <Retry name="TouchRetry" num_failures="{touch_attempts}">
                    <Sequence name="Touch">
                      <MoveAbove name="MoveAbove" state="{state}"/>
                      <BiasTactile name="BiasTactile" state="{state}"/>
                      <Descend name="Descend" state="{state}"/>
                      <ReadTactileMap name="ReadTactileMap" state="{state}"/>
                    </Sequence>
                  </Retry>
                  <ClassifyContact name="ClassifyContact" state="{state}"/>
                </Sequence>
                <ProbeFailed name="ProbeFailed" state="{state}"/>
              </Fallback>
              <Fallback name="Decide">
                <Sequence name="OnCable">
                  <AddTactilePoint name="AddTactilePoint" state="{state}"/>
                  <CheckStop name="CheckStop" state="{state}"/>
                </Sequence>
                <RotateSearch name="RotateSearch" state="{state}"/>
              </Fallback>
              <ExplorationFinished name="ExplorationFinished" state="{state}"/>
            </Sequence>
          </Fallback>
        </Retry>
      </Sequence>
      <Retract name="Retract" state="{state}"/>
    </Scoped>
  </BehaviorTree>
</root>
