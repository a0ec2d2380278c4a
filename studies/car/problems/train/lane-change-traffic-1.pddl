; Lane change in traffic: a car drives in the left lane l1 at s2; the lane change to l1
; has to wait until the autonomous car has passed it.
(define (problem lane-change-traffic-1)
  (:domain car)
  (:objects
    ego c1 - car
    l1 l2 l3 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (leftof l2 l3)
    (at c1 s2 l1)
    (occupied s2 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
