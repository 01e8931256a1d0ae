<?xml version="1.0" encoding="UTF-8"?>
<!--
  The ablation of the grasp cycle WITHOUT mask-based grasp correction: the
  network's grasp candidate is lifted and executed as it is (the paper's
  "raw" baseline). Everything else is trees/grasp_cycle.xml.

  One cycle per instruction: wait for it, then attempt the grasp (at most 3
  attempts) under a cancel guard, place the object and report. Each stage has
  its matching recovery:
    Perceive      -> re-perceive (camera gave no frame, network error)
    Plan (IK)     -> the next grasp candidate when the pose is unreachable
    GraspVerify   -> open, retreat, then the attempt fails and is retried
  Failures that a retry cannot fix (a click on the table, a category that is
  not in view) end the cycle at once. Every failure's reason code is on the
  blackboard at /reason; the result reports it.
-->
<root BTCPP_format="4" main_tree_to_execute="GraspCycleNoCorrection">
  <BehaviorTree ID="GraspCycleNoCorrection">
    <Sequence name="Cycle" memory="true">
      <AwaitInstruction name="AwaitInstruction" instruction="{instruction}"/>
      <Fallback name="RunOrReportFailure" memory="true">
        <Sequence name="RunAndReport" memory="true">
          <Parallel name="CancelGuard" policy="success_on_one">
            <UntilCancelled name="UntilCancelled" instruction="{instruction}"/>
            <BoundedRetry name="Attempts" attempts="3"
                          give_up_on="no_object_at_point,target_not_found,unknown_category,bad_prompt">
              <SubTree ID="Attempt" name="Attempt" instruction="{instruction}"/>
            </BoundedRetry>
          </Parallel>
          <ReportResult name="ReportSuccess" instruction="{instruction}" success="true"/>
        </Sequence>
        <ReportResult name="ReportFailure" instruction="{instruction}" success="false"/>
      </Fallback>
    </Sequence>
  </BehaviorTree>

  <!-- One attempt: from a clear view to the object placed in the drop zone. -->
  <BehaviorTree ID="Attempt">
    <Sequence name="Steps" memory="true">
      <OpenGripper name="OpenGripper"/>
      <GoHome name="ClearView"/>
      <Retry name="RePerceive" num_failures="3">
        <Perceive name="Perceive" frame="{frame}" maps="{maps}"/>
      </Retry>
      <SelectTarget name="SelectTarget" instruction="{instruction}" frame="{frame}" maps="{maps}" k="5"
                    mask="{mask}" candidates="{candidates}" candidate_index="{candidate_index}"/>
      <RecoveryNode name="PlanOrNextCandidate" retries="4"
                    recover_on="unreachable,no_convergence,joint_limits,table_clearance,path_deviation,no_depth">
        <Sequence name="PoseAndPlan" memory="true">
          <UseRawGrasp name="RawGrasp" frame="{frame}" mask="{mask}" candidates="{candidates}"
                       candidate_index="{candidate_index}" raw_grasp="{raw_grasp}" grasp="{grasp}" grasp_pose="{grasp_pose}"/>
          <Plan name="Plan" grasp_pose="{grasp_pose}" plan="{plan}"/>
        </Sequence>
        <NextCandidate name="NextCandidate" candidates="{candidates}" index="{candidate_index}" next_index="{candidate_index}"/>
      </RecoveryNode>
      <Execute name="Pick" plan="{plan}" phase="pick"/>
      <Execute name="Lift" plan="{plan}" phase="lift"/>
      <Fallback name="VerifyOrRelease" memory="true">
        <GraspVerify name="GraspVerify" settle_s="0.3"/>
        <SuccessIsFailure name="ReleaseThenRetry">
          <Sequence name="Release" memory="true">
            <OpenGripper name="Drop"/>
            <Retreat name="Retreat" distance="0.10"/>
          </Sequence>
        </SuccessIsFailure>
      </Fallback>
      <Execute name="Place" plan="{plan}" phase="place"/>
    </Sequence>
  </BehaviorTree>
</root>
