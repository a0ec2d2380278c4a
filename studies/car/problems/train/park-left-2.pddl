; Parking on the left between two parked cars (at s1 and s3 of lane l1).
(define (problem park-left-2)
  (:domain car)
  (:objects
    ego p1 p2 - car
    l1 l2 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (at p1 s1 l1)
    (at p2 s3 l1)
    (occupied s1 l1)
    (occupied s3 l1)
    (hazard s0 l1)
    (hazard s2 l1)
    (parkingspot s2 l1)
    (stopallowed s2 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s2 l1)
    (stopped ego)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
