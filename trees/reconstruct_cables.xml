<?xml version="1.0" encoding="UTF-8"?>
<!--
  The seed's Algorithm 1 (cabletouch): acquire, segment, process masks, fit the plane, cluster;
  for each cluster: skeleton, cloud, downsample/filter, project, endpoints, then the exploration
  subtree (explore_endpoint.xml, Algorithm 2) for each endpoint; then (default mode) the visual
  clouds registered onto the touches; for each cluster: merge, second sort, B-spline; then
  evaluate (when ground truth exists) and record under /result/*.
-->
<root BTCPP_format="4" main_tree_to_execute="ReconstructCables">
  <include path="explore_endpoint.xml"/>
  <BehaviorTree ID="ReconstructCables" touch_attempts="3">
    <Sequence name="Reconstruct">
      <AcquireImage name="AcquireImage" frame="{frame}"/>
      <Segment name="Segment" frame="{frame}" segmentation="{segmentation}"/>
      <ProcessMasks name="ProcessMasks" segmentation="{segmentation}"
                    support_mask="{support_mask}" cable_mask="{cable_mask}"/>
      <FitPlane name="FitPlane" frame="{frame}" support_mask="{support_mask}" plane="{plane}"/>
      <ClusterCables name="ClusterCables" frame="{frame}" cable_mask="{cable_mask}" plane="{plane}"
                     cables="{cables}"/>
      <ForEachItem name="ForEachCable" items="{cables}" item="{cable}" index="{cable_index}">
        <Sequence name="Cable">
          <Skeletonize name="Skeletonize" cable="{cable}"/>
          <ToPointCloud name="ToPointCloud" cable="{cable}" frame="{frame}" plane="{plane}"/>
          <DownsampleAndFilter name="DownsampleAndFilter" cable="{cable}"/>
          <ProjectOnPlane name="ProjectOnPlane" cable="{cable}" plane="{plane}"/>
          <DetectEndpoints name="DetectEndpoints" cable="{cable}" plane="{plane}"
                           endpoints="{endpoints}"/>
          <ForEachItem name="ForEachEndpoint" items="{endpoints}" item="{endpoint}">
            <SubTree ID="ExploreEndpoint" name="Explore" endpoint="{endpoint}" plane="{plane}"
                     touch_attempts="{touch_attempts}"/>
          </ForEachItem>
        </Sequence>
      </ForEachItem>
      <RegisterTouch name="RegisterTouch" cables="{cables}" plane="{plane}"/>
      <ForEachItem name="ForEachCableModel" items="{cables}" item="{cable}">
        <Sequence name="CableModel">
          <MergeTactile name="Merge" cable="{cable}"/>
          <SortMerged name="SortMerged" cable="{cable}" plane="{plane}"/>
          <FitBSpline name="FitBSpline" cable="{cable}" plane="{plane}"/>
        </Sequence>
      </ForEachItem>
      <Evaluate name="Evaluate" cables="{cables}" metrics="{metrics}"/>
      <Record name="Record" cables="{cables}" metrics="{metrics}"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="AcquireImage">
      <description>``AcquireImage``: one aligned RGB-D capture; SUCCESS with ``frame``, FAILURE "camera: …".</description>
      <output_port name="frame" type="RGBDFrame" />
    </Action>
    <Action ID="AddTactilePoint">
      <description>On a ``cable`` contact: add p_new to P_tactile and turn R_d as the policy says</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="BeginExploration">
      <description>Set up Algorithm 2 for one endpoint: R_d from ẑ and the previous sorted point, the</description>
      <input_port name="endpoint" type="EndpointTask">the endpoint to explore from</input_port>
      <input_port name="plane" type="Plane">the support plane</input_port>
      <output_port name="state" type="ExplorationState" />
    </Action>
    <Action ID="BiasTactile">
      <description>Re-bias the pad in the air, then wait for a fresh frame.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
      <input_port name="timeout_s" type="float" default="0.2">option</input_port>
    </Action>
    <Action ID="CheckStop">
      <description>Stop if p_new is within d_min of another endpoint (which is then no longer one).</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="ClassifyContact">
      <description>indicator ‖H‖ vs t_H → decision ``cable`` / ``plane`` (``none`` without contact),</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="ClusterCables">
      <description>Cable instances of the cable mask → one :class:`CableWork` per cluster.</description>
      <input_port name="frame" type="RGBDFrame" />
      <input_port name="cable_mask" type="ndarray" />
      <input_port name="plane" type="Plane">the support plane</input_port>
      <output_port name="cables" type="list" />
    </Action>
    <Action ID="ComputeExplorationPoint">
      <description>t_e ← last point + Δy along R_d's y, on the plane; pose above it at the safe height</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="Descend">
      <description>Descend along -ẑ until the pad touches, as the policy's :class:`Descent` says.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="DetectEndpoints">
      <description>``EndpointsDetection`` (first sort) → P_sorted, E and the endpoint tasks.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
      <input_port name="plane" type="Plane" />
      <output_port name="endpoints" type="list" />
    </Action>
    <Action ID="DownsampleAndFilter">
      <description>``DownsampleAndFilter`` (``pipeline.downsample_stage``); always SUCCESS.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
    </Action>
    <Action ID="Evaluate">
      <description>Compare the cable models with the ground truth when there is one.</description>
      <input_port name="cables" type="list" />
      <output_port name="metrics" type="dict" />
    </Action>
    <Action ID="ExplorationFinished">
      <description>SUCCESS when this endpoint is done (or the step budget is spent), else FAILURE.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="FitBSpline">
      <description>``BSplineInterpolation`` of the sorted merged points → the cable model.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
      <input_port name="plane" type="Plane" />
    </Action>
    <Action ID="FitPlane">
      <description>``RANSAC`` on the support cloud → the plane and its normal ẑ (toward the camera).</description>
      <input_port name="frame" type="RGBDFrame" />
      <input_port name="support_mask" type="ndarray" />
      <output_port name="plane" type="Plane" />
      <input_port name="pixel_step" type="int" default="4">option</input_port>
    </Action>
    <Decorator ID="ForEachItem">
      <input_port name="items" type="list">the list to iterate</input_port>
      <output_port name="item" type="object">the current item</output_port>
      <output_port name="index" type="int">index of the current item</output_port>
      <input_port name="continue_on_failure" type="bool" default="True">option</input_port>
    </Decorator>
    <Action ID="HoverAlong">
      <description>Hover the pad at ``hover_height_m`` over each reconstructed cable, end to end.</description>
      <input_port name="cables" type="list" />
      <input_port name="plane" type="object" />
      <input_port name="spacing_m" type="float" default="0.02">option</input_port>
    </Action>
    <Action ID="MergeTactile">
      <description>P_merged ← P_sorted ∪ P_tactile.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
    </Action>
    <Action ID="MoveAbove">
      <description>Go to the safe height over the exploration point, orientation R_d.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="ProbeFailed">
      <description>What to do when the probe failed: skip an unreachable point, abandon on faults.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Action ID="ProcessMasks">
      <description>``MaskProcessing``: blur and contour removal of the cable mask; SUCCESS with both masks.</description>
      <input_port name="segmentation" type="object" />
      <output_port name="support_mask" type="ndarray" />
      <output_port name="cable_mask" type="ndarray" />
    </Action>
    <Action ID="ProjectOnPlane">
      <description>``PlaneProjection`` along ẑ (``pipeline.plane_projection``); always SUCCESS.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
      <input_port name="plane" type="Plane" />
    </Action>
    <Action ID="ReadTactileMap">
      <description>``AcquireTactileMap``: the first frame at or after the contact, or (the policy's</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
      <input_port name="timeout_s" type="float" default="0.1">option</input_port>
    </Action>
    <Action ID="Record">
      <description>Publish the result under ``/result/*`` and into the record; always SUCCESS.</description>
      <input_port name="cables" type="list" />
      <input_port name="metrics" type="dict" />
    </Action>
    <Action ID="RegisterTouch">
      <description>Shift every cable's visual points onto where the pad felt the cables (``default``).</description>
      <input_port name="cables" type="list">every CableWork of the run</input_port>
      <input_port name="plane" type="Plane" />
    </Action>
    <Action ID="Retract">
      <description>Bring the pad straight up to the safe height over where it is.</description>
      <input_port name="state" type="ExplorationState" />
    </Action>
    <Action ID="RotateSearch">
      <description>No cable here: R_d ← the next direction of the bounded rotation schedule.</description>
      <input_port name="state" type="ExplorationState">Algorithm 2 loop state</input_port>
    </Action>
    <Control ID="Scoped">
      <description>Composite of exactly two children ``[main, post]``; post always runs (see module).</description>
      <input_port name="preempt_timeout_s" type="float" default="10.0">option</input_port>
      <input_port name="preempt_period_s" type="float" default="0.01">option</input_port>
    </Control>
    <Action ID="Segment">
      <description>``SemanticSegmentation`` with the prompt: support and cable masks.</description>
      <input_port name="frame" type="RGBDFrame" />
      <output_port name="segmentation" type="object" />
    </Action>
    <Action ID="Skeletonize">
      <description>``Skeletonization`` (scikit-image) of the cluster mask; FAILURE "empty skeleton".</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
    </Action>
    <Action ID="SortMerged">
      <description>Second ``EndpointsDetection`` on P_merged → the ordered points of the cable.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
      <input_port name="plane" type="Plane" />
    </Action>
    <Action ID="ToPointCloud">
      <description>``ImageToPointCloud`` of the skeleton, and the cable radius.</description>
      <input_port name="cable" type="CableWork">the cluster being rebuilt</input_port>
      <input_port name="frame" type="RGBDFrame" />
      <input_port name="plane" type="Plane" />
    </Action>
    <SubTree ID="ReconstructCables">
      <input_port name="touch_attempts" default="3" />
    </SubTree>
  </TreeNodesModel>
</root>
