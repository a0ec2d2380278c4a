; Merging from a short on-ramp: l3 ends at s2 and a car in the middle lane l2 is level
; with the autonomous car, so it can only merge at s1.
(define (problem merge-2)
  (:domain car)
  (:objects
    ego c1 - car
    l1 l2 l3 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l3)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (leftof l2 l3)
    (at c1 s0 l2)
    (occupied s0 l2)
    (occupied s2 l3)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
