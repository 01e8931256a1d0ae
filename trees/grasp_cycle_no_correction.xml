<?xml version="1.0" encoding="UTF-8"?>
<!--
  The ablation of the grasp cycle WITHOUT mask-based grasp correction: the
  network's grasp candidate is lifted and executed as it is (the paper's
  "raw" baseline). Everything else is trees/grasp_cycle.xml.

  One cycle per instruction: wait for it, then attempt the grasp (at most 3
  attempts) under a cancel guard, place the object and report. Each stage has
  its matching recovery:
    Perceive      -> re-perceive (camera gave no frame, network error)
    Plan (IK)     -> the next grasp candidate when the pose is unreachable or a finger would land on a neighbour
    GraspVerify   -> open, retreat, then the attempt fails and is retried
    StillHeld     -> (over the drop zone, before the release) the same
  Failures that a retry cannot fix (a click on the table, a category that is
  not in view) end the cycle at once. Every leaf writes its failure's reason
  code to {reason} (its reason port), where the recovery nodes read it.
-->
<root BTCPP_format="4" main_tree_to_execute="GraspCycleNoCorrection">
  <BehaviorTree ID="GraspCycleNoCorrection">
    <Sequence name="Cycle">
      <AwaitInstruction name="AwaitInstruction" instruction="{instruction}" failed_grasps="{failed_grasps}"
                        sighting="{sighting}" reason="{reason}"/>
      <Fallback name="RunOrReportFailure">
        <Sequence name="RunAndReport">
          <Parallel name="CancelGuard" success_count="1" failure_count="1">
            <UntilCancelled name="UntilCancelled" instruction="{instruction}"/>
            <BoundedRetry name="Attempts" attempts="3" reason="{reason}"
                          give_up_on="no_object_at_point,target_not_found,unknown_category,bad_prompt">
              <SubTree ID="Attempt" name="Attempt" instruction="{instruction}" failed_grasps="{failed_grasps}"
                       sighting="{sighting}" frame="{frame}" mask="{mask}" reason="{reason}"/>
            </BoundedRetry>
          </Parallel>
          <ReportResult name="ReportSuccess" instruction="{instruction}" success="true" frame="{frame}" mask="{mask}"/>
        </Sequence>
        <ReportResult name="ReportFailure" instruction="{instruction}" success="false" frame="{frame}" mask="{mask}"/>
      </Fallback>
    </Sequence>
  </BehaviorTree>

  <!-- One attempt: from a clear view to the object placed in the drop zone. -->
  <BehaviorTree ID="Attempt">
    <Sequence name="Steps">
      <OpenGripper name="OpenGripper" reason="{reason}"/>
      <GoHome name="ClearView" reason="{reason}"/>
      <RetryUntilSuccessful name="RePerceive" num_attempts="3">
        <Perceive name="Perceive" frame="{frame}" maps="{maps}" reason="{reason}"/>
      </RetryUntilSuccessful>
      <SelectTarget name="SelectTarget" instruction="{instruction}" frame="{frame}" maps="{maps}" k="5"
                    failed_grasps="{failed_grasps}" seen_before="{sighting}" seen="{sighting}"
                    mask="{mask}" candidates="{candidates}" candidate_index="{candidate_index}" reason="{reason}"/>
      <RecoveryNode name="PlanOrNextCandidate" number_of_retries="4" reason="{reason}"
                    recover_on="unreachable,no_convergence,joint_limits,table_clearance,path_deviation,no_depth,fingers_blocked,bad_grasp">
        <Sequence name="PoseAndPlan">
          <UseRawGrasp name="RawGrasp" frame="{frame}" mask="{mask}" candidates="{candidates}"
                       candidate_index="{candidate_index}" raw_grasp="{raw_grasp}" grasp="{grasp}" grasp_pose="{grasp_pose}" reason="{reason}"/>
          <Plan name="Plan" grasp_pose="{grasp_pose}" plan="{plan}" reason="{reason}"/>
        </Sequence>
        <NextCandidate name="NextCandidate" candidates="{candidates}" index="{candidate_index}" next_index="{candidate_index}" cause="{reason}" reason="{reason}"/>
      </RecoveryNode>
      <Execute name="Pick" plan="{plan}" phase="pick" reason="{reason}"/>
      <Execute name="Lift" plan="{plan}" phase="lift" reason="{reason}"/>
      <Fallback name="VerifyOrRelease">
        <GraspVerify name="GraspVerify" settle_s="2.0" raw_grasp="{raw_grasp}" grasp="{grasp}"
                     failed_before="{failed_grasps}" failed_after="{failed_grasps}" reason="{reason}"/>
        <ForceFailure name="ReleaseThenRetry">
          <Sequence name="Release">
            <OpenGripper name="Drop" reason="{reason}"/>
            <Retreat name="Retreat" distance="0.10" reason="{reason}"/>
          </Sequence>
        </ForceFailure>
      </Fallback>
      <Execute name="Carry" plan="{plan}" phase="carry" reason="{reason}"/>
      <Fallback name="StillHeldOrRelease">
        <GraspVerify name="StillHeld" settle_s="0.0" raw_grasp="{raw_grasp}" grasp="{grasp}"
                     failed_before="{failed_grasps}" failed_after="{failed_grasps}" reason="{reason}"/>
        <ForceFailure name="ReleaseDroppedThenRetry">
          <Sequence name="ReleaseDropped">
            <OpenGripper name="OpenEmpty" reason="{reason}"/>
            <Retreat name="RetreatEmpty" distance="0.10" reason="{reason}"/>
          </Sequence>
        </ForceFailure>
      </Fallback>
      <Execute name="Place" plan="{plan}" phase="place" reason="{reason}"/>
    </Sequence>
  </BehaviorTree>
  <!-- Node types and ports for Groot2, as printed by the nodes-model option of `executive show`. -->
  <TreeNodesModel>
    <Action ID="AwaitInstruction">
      <output_port name="instruction" type="Instruction">the instruction this cycle serves</output_port>
      <output_port name="failed_grasps" type="tuple">Grasp2D that failed in this cycle: none yet</output_port>
      <output_port name="sighting" type="TargetSighting">where the target was last seen: nowhere yet</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Decorator ID="BoundedRetry">
      <input_port name="reason" type="str">the key the leaves below write their failure's reason to</input_port>
      <input_port name="attempts" default="3"/>
      <input_port name="give_up_on" default=""/>
    </Decorator>
    <Action ID="CorrectPose">
      <input_port name="frame" type="RGBDFrame"></input_port>
      <input_port name="mask" type="TargetMask"></input_port>
      <input_port name="candidates" type="list"></input_port>
      <input_port name="candidate_index" type="int"></input_port>
      <input_port name="failed_grasps" type="tuple">Grasp2D that failed in this cycle</input_port>
      <output_port name="raw_grasp" type="Grasp2D">the candidate as the network proposed it</output_port>
      <output_port name="grasp" type="Grasp2D">the grasp to execute (corrected or raw)</output_port>
      <output_port name="grasp_pose" type="GraspPose">the grasp in the robot base frame</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="Execute">
      <input_port name="plan" type="PickPlacePlan"></input_port>
      <input_port name="phase" type="str" default="pick">pick | lift | carry | place</input_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="GoHome">
      <input_port name="tolerance" type="float" default="0.02">rad per joint counted as home</input_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="GraspVerify">
      <input_port name="settle_s" type="float" default="0.3">robot seconds to wait before checking</input_port>
      <input_port name="min_opening" type="float" default="0.004">m; a closer grip holds nothing</input_port>
      <input_port name="timeout_s" type="float" default="2.0">robot seconds to wait for the fingers to rest</input_port>
      <input_port name="raw_grasp" type="Grasp2D">the candidate as the network proposed it</input_port>
      <input_port name="grasp" type="Grasp2D">the grasp executed (corrected or raw)</input_port>
      <input_port name="failed_before" type="tuple">Grasp2D that failed earlier in this cycle</input_port>
      <output_port name="failed_after" type="tuple">those, and this grasp if it failed</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="NextCandidate">
      <input_port name="candidates" type="list"></input_port>
      <input_port name="index" type="int"></input_port>
      <input_port name="cause" type="str">the reason the last candidate failed</input_port>
      <output_port name="next_index" type="int"></output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="OpenGripper">
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="Perceive">
      <input_port name="frame_timeout_s" type="float" default="2.0">robot seconds to wait for a camera frame</input_port>
      <output_port name="frame" type="RGBDFrame">the RGB-D frame perceived</output_port>
      <output_port name="maps" type="GraspMaps">grasp quality / angle / width per pixel</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="Plan">
      <input_port name="grasp_pose" type="GraspPose"></input_port>
      <output_port name="plan" type="PickPlacePlan">pick / lift / place steps</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Control ID="RecoveryNode">
      <input_port name="reason" type="str">the key the leaves below write their failure's reason to</input_port>
      <input_port name="number_of_retries" default="3"/>
      <input_port name="recover_on" default=""/>
    </Control>
    <Action ID="ReportResult">
      <input_port name="instruction" type="Instruction"></input_port>
      <input_port name="success" type="bool" default="True">whether this branch reports a success</input_port>
      <input_port name="frame" type="RGBDFrame">the latest frame, drawn with --save-images</input_port>
      <input_port name="mask" type="TargetMask">the latest target mask, drawn with it</input_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="Retreat">
      <input_port name="distance" type="float" default="0.1">m, straight up</input_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="SelectTarget">
      <input_port name="instruction" type="Instruction"></input_port>
      <input_port name="frame" type="RGBDFrame"></input_port>
      <input_port name="maps" type="GraspMaps"></input_port>
      <input_port name="failed_grasps" type="tuple">Grasp2D that failed in this cycle: tried last</input_port>
      <input_port name="seen_before" type="TargetSighting">where the target was last seen</input_port>
      <input_port name="k" type="int" default="5">grasp candidates to keep</input_port>
      <input_port name="search_radius_m" type="float" default="0.25">on a retry, how far from its last place the target is looked for</input_port>
      <output_port name="mask" type="TargetMask"></output_port>
      <output_port name="candidates" type="list">Grasp2D candidates inside the mask, best first</output_port>
      <output_port name="candidate_index" type="int">the candidate being tried</output_port>
      <output_port name="seen" type="TargetSighting">where the target is seen now</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="UntilCancelled">
      <input_port name="instruction" type="Instruction"></input_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <Action ID="UseRawGrasp">
      <input_port name="frame" type="RGBDFrame"></input_port>
      <input_port name="mask" type="TargetMask"></input_port>
      <input_port name="candidates" type="list"></input_port>
      <input_port name="candidate_index" type="int"></input_port>
      <output_port name="raw_grasp" type="Grasp2D">the candidate as the network proposed it</output_port>
      <output_port name="grasp" type="Grasp2D">the grasp to execute (corrected or raw)</output_port>
      <output_port name="grasp_pose" type="GraspPose">the grasp in the robot base frame</output_port>
      <output_port name="reason" type="str">the reason code of this leaf's last failure, for the recovery nodes</output_port>
    </Action>
    <SubTree ID="Attempt">
      <inout_port name="failed_grasps"/>
      <output_port name="frame"/>
      <input_port name="instruction"/>
      <output_port name="mask"/>
      <inout_port name="reason"/>
      <inout_port name="sighting"/>
    </SubTree>
  </TreeNodesModel>
</root>
