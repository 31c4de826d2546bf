<?xml version="1.0" encoding="UTF-8"?>
<!--
  A composed cabling task (cabletouch): reconstruct the cables (reconstruct_cables.xml as a
  SubTree), then hover the pad along each reconstructed cable at a safe height, end to end
  (a stand-in for routing). Any retract scope of the reconstruction still applies.
-->
<root BTCPP_format="4" main_tree_to_execute="InspectAndTrace">
  <include path="reconstruct_cables.xml"/>
  <BehaviorTree ID="InspectAndTrace" touch_attempts="3">
    <Sequence name="InspectAndTrace">
      <SubTree ID="ReconstructCables" name="Reconstruction" cables="{cables}" plane="{plane}"
               touch_attempts="{touch_attempts}"/>
      <HoverAlong name="HoverAlong" cables="{cables}" plane="{plane}"/>
    </Sequence>
  </BehaviorTree>
</root>
