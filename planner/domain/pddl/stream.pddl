; Streams of the tamp domain: samplers of placements and grasps, inverse kinematics with a
; straight approach, RRT-Connect motions (free and holding) among the objects where they
; stand, and collision tests.
(define (stream tamp)
  ; (AnyGrasp ?o ?p): every grasp of ?o is tried at ?p (the scene's poses, the sampled ones and
  ; a skill's effects); a pose made for one grasp has its configuration from its own stream.
  (:stream sample-pose
    :inputs (?o ?s) :domain (Stackable ?o ?s)
    :outputs (?p) :certified (and (Pose ?o ?p) (AnyGrasp ?o ?p) (Supported ?o ?p ?s)))
  ; An object the hand holds only by its rim (the plate) is put down with the rim it is held
  ; by over a table's side, so the lower finger passes under it: the pose follows the grasp,
  ; and the configuration that puts it there comes with it (trying every other grasp at a pose
  ; made for one would multiply the configurations, and the motions between them, by 16).
  (:stream sample-edge-pose
    :inputs (?o ?g ?s) :domain (and (EdgeStackable ?o ?s) (Grasp ?o ?g))
    :outputs (?p ?q ?t)
    :certified (and (Pose ?o ?p) (Supported ?o ?p ?s) (Conf ?q) (Traj ?t) (Kin ?o ?p ?g ?q ?t)
                    (GraspConf ?o ?g ?q)))
  (:stream sample-grasp
    :inputs (?o) :domain (Graspable ?o)
    :outputs (?g) :certified (Grasp ?o ?g))
  (:stream inverse-kinematics
    :inputs (?o ?p ?g) :domain (and (AnyGrasp ?o ?p) (Grasp ?o ?g))
    :outputs (?q ?t) :certified (and (Conf ?q) (Traj ?t) (Kin ?o ?p ?g ?q ?t) (GraspConf ?o ?g ?q)))
  ; Motions read the state (PDDLStream's fluent streams): each is planned among the objects
  ; where they stand when the plan makes it, so no collision test between a motion and a pose
  ; is needed, and none is instantiated for every optimistic motion and every pose.
  (:stream plan-free-motion
    :inputs (?q1 ?q2) :domain (and (Conf ?q1) (Conf ?q2))
    :fluents (AtPose)
    :outputs (?t) :certified (FreeMotion ?q1 ?t ?q2))
  ; Holding ?o with ?g, the arm goes from where it grasped it so to where it puts it down so:
  ; both ends are configurations of that grasp, which keeps the optimistic motions few.
  (:stream plan-holding-motion
    :inputs (?q1 ?q2 ?o ?g) :domain (and (GraspConf ?o ?g ?q1) (GraspConf ?o ?g ?q2))
    :fluents (AtPose)
    :outputs (?t) :certified (HoldingMotion ?q1 ?t ?q2 ?o ?g))
  (:stream test-cfree-pose-pose
    :inputs (?o ?p ?o2 ?p2) :domain (and (Pose ?o ?p) (Pose ?o2 ?p2))
    :certified (CFreePosePose ?o ?p ?o2 ?p2))
  (:stream test-cfree-approach-pose
    :inputs (?o ?p ?g ?o2 ?p2) :domain (and (Pose ?o ?p) (Grasp ?o ?g) (Pose ?o2 ?p2))
    :certified (CFreeApproachPose ?o ?p ?g ?o2 ?p2))
  (:function (Distance ?q1 ?q2) (and (Conf ?q1) (Conf ?q2))))
