; Merging from the on-ramp l3 (which ends at s3) behind a car in the middle lane at s1.
(define (problem merge-4)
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
