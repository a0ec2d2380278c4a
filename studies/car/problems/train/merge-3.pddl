; Merging behind a car: the on-ramp l3 ends at s2 and a car in the middle lane l2 is level
; with the autonomous car at s0.
(define (problem merge-3)
  (:domain car)
  (:objects
    ego c1 - car
    l2 l3 - lane
    s0 s1 s2 s3 s4 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l3)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (next s3 s4)
    (leftof l2 l3)
    (at c1 s0 l2)
    (occupied s0 l2)
    (occupied s2 l3)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
