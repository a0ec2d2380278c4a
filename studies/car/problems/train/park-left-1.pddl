; Parking on the left: a free space at s3 of the left lane l1, in front of a parked car
; at s4; the car must end stopped in the space.
(define (problem park-left-1)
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
    (at p1 s4 l1)
    (occupied s4 l1)
    (hazard s3 l1)
    (parkingspot s3 l1)
    (stopallowed s3 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (stopped ego)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
