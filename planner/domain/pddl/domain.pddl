; Pick and place with motion for the Panda cell, in PDDLStream form: every continuous value
; (pose, grasp, configuration, trajectory) is an object produced by a stream (stream.pddl),
; and every geometric fact the actions need is certified by one. The skills issue adds
; Retrieve, EdgePush (effects written (Around ?o ?xg)) and Observe on top of this domain.
(define (domain tamp)
  (:requirements :strips :derived-predicates :negative-preconditions :equality :action-costs)
  (:predicates
    ; scene facts
    (Graspable ?o) (Surface ?s) (Stackable ?o ?s) (EdgeStackable ?o ?s) (Tool ?o)
    ; stream certificates
    (Pose ?o ?p) (AnyGrasp ?o ?p) (Grasp ?o ?g) (Conf ?q) (Traj ?t)
    (Supported ?o ?p ?s)
    (Kin ?o ?p ?g ?q ?t) (GraspConf ?o ?g ?q)
    (FreeMotion ?q1 ?t ?q2)
    (HoldingMotion ?q1 ?t ?q2 ?o ?g)
    (CFreePosePose ?o ?p ?o2 ?p2)
    (CFreeApproachPose ?o ?p ?g ?o2 ?p2)
    ; a skill's effect value ?x puts ?o at ?p once observed (certified by the skill's sigma)
    (Observes ?o ?x ?p)
    ; ?o can be found at ?p without the plan placing it there: where the scene has it, or
    ; where a skill leaves it. Skills start only from such poses (a plan has no reason to
    ; place something where a skill must fetch it), which keeps the optimistic poses few.
    (Resting ?o ?p)
    ; state
    (AtPose ?o ?p) (AtGrasp ?o ?g) (HandEmpty) (AtConf ?q) (CanMove)
    ; ?o lies somewhere near a skill's sub-goal ?x, its pose not yet seen
    (Around ?o ?x)
    ; derived
    (On ?o ?s) (Holding ?o) (UnsafePose ?o ?p) (UnsafeEffect ?o ?x ?p) (UnsafeApproach ?o ?p ?g)
    (Uncertain))
  (:functions (total-cost) (Distance ?q1 ?q2))

  ; Moving alternates with manipulating (CanMove), which keeps the search from chaining
  ; motions that a single motion covers.
  (:action move_free
    :parameters (?q1 ?q2 ?t)
    :precondition (and (FreeMotion ?q1 ?t ?q2) (AtConf ?q1) (HandEmpty) (CanMove)
                       (not (Uncertain)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove))
                 (increase (total-cost) (Distance ?q1 ?q2))))
  (:action move_holding
    :parameters (?q1 ?q2 ?o ?g ?t)
    :precondition (and (HoldingMotion ?q1 ?t ?q2 ?o ?g) (AtConf ?q1) (AtGrasp ?o ?g) (CanMove)
                       (not (Uncertain)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove))
                 (increase (total-cost) (Distance ?q1 ?q2))))
  ; ?q is the grasp configuration, ?t the straight approach from the pre-grasp and back.
  (:action pick
    :parameters (?o ?p ?g ?q ?t)
    :precondition (and (Kin ?o ?p ?g ?q ?t) (AtPose ?o ?p) (HandEmpty) (AtConf ?q)
                       (not (UnsafeApproach ?o ?p ?g)) (not (Uncertain)))
    :effect (and (AtGrasp ?o ?g) (CanMove) (not (AtPose ?o ?p)) (not (HandEmpty))
                 (increase (total-cost) 1)))
  (:action place
    :parameters (?o ?p ?g ?q ?t)
    :precondition (and (Kin ?o ?p ?g ?q ?t) (AtGrasp ?o ?g) (AtConf ?q)
                       (not (UnsafePose ?o ?p)) (not (UnsafeApproach ?o ?p ?g))
                       (not (Uncertain)))
    :effect (and (AtPose ?o ?p) (HandEmpty) (CanMove) (not (AtGrasp ?o ?g))
                 (increase (total-cost) 1)))

  ; Paper, Listing 2: the camera settles an uncertain effect. In planning ?p is sigma's
  ; optimistic effect pose; in execution, the pose perception reports replaces it.
  ; An effect pose that overlaps another object where it stands cannot be what the camera
  ; sees (the skill's data never had that object in its way): the plan must not assume it.
  (:action observe
    :parameters (?o ?x ?p)
    :precondition (and (Around ?o ?x) (Observes ?o ?x ?p) (not (UnsafeEffect ?o ?x ?p)))
    :effect (and (AtPose ?o ?p) (not (Around ?o ?x))))

  (:derived (On ?o ?s)
    (exists (?p) (and (Supported ?o ?p ?s) (AtPose ?o ?p))))
  ; No motion is planned while some object's pose is uncertain.
  (:derived (Uncertain)
    (exists (?o ?x) (Around ?o ?x)))
  (:derived (Holding ?o)
    (exists (?g) (and (Grasp ?o ?g) (AtGrasp ?o ?g))))
  (:derived (UnsafePose ?o ?p)
    (exists (?o2 ?p2) (and (Pose ?o ?p) (Pose ?o2 ?p2) (AtPose ?o2 ?p2) (not (= ?o ?o2))
                           (not (CFreePosePose ?o ?p ?o2 ?p2)))))
  ; The objects of the same effect state stand as the skill left them (touching, often).
  (:derived (UnsafeEffect ?o ?x ?p)
    (exists (?o2 ?p2) (and (Observes ?o ?x ?p) (Pose ?o2 ?p2) (AtPose ?o2 ?p2) (not (= ?o ?o2))
                           (not (Observes ?o2 ?x ?p2)) (not (CFreePosePose ?o ?p ?o2 ?p2)))))
  (:derived (UnsafeApproach ?o ?p ?g)
    (exists (?o2 ?p2) (and (Pose ?o ?p) (Grasp ?o ?g) (Pose ?o2 ?p2) (AtPose ?o2 ?p2)
                           (not (= ?o ?o2)) (not (CFreeApproachPose ?o ?p ?g ?o2 ?p2))))))
