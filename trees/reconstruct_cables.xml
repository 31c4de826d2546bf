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
      <ClusterCables name="ClusterCables" frame="{frame}" cable_mask="{cable_mask}"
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
          <FitBSpline name="FitBSpline" cable="{cable}"/>
        </Sequence>
      </ForEachItem>
      <Evaluate name="Evaluate" cables="{cables}" metrics="{metrics}"/>
      <Record name="Record" cables="{cables}" metrics="{metrics}"/>
    </Sequence>
  </BehaviorTree>
</root>
