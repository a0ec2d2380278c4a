; Parking on the left at s4 of lane l1, past a parked car at s2.
(define (problem park-left-3)
  (:domain car)
  (:objects
    ego p1 - car
    l1 l2 - lane
    s0 s1 s2 s3 s4 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (next s3 s4)
    (leftof l1 l2)
    (at p1 s2 l1)
    (occupied s2 l1)
    (hazard s1 l1)
    (parkingspot s4 l1)
    (stopallowed s4 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l1)
    (stopped ego)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
