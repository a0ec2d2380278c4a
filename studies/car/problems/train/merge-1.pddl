; Merging: the autonomous car is on the on-ramp lane l3, which ends at s3; a car drives
; in the middle lane l2 at s1, so the gap to merge into is at s2.
(define (problem merge-1)
  (:domain car)
  (:objects
    ego c1 - car
    l1 l2 l3 - lane
    s0 s1 s2 s3 s4 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l3)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (next s3 s4)
    (leftof l1 l2)
    (leftof l2 l3)
    (at c1 s1 l2)
    (occupied s1 l2)
    (occupied s3 l3)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
