; Merging from the on-ramp l3 (ends at s3, low speed limit where the lanes meet at s2),
; slow and already signalling left; a car in the middle lane at s1.
(define (problem merge-5)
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
    (speedlimit s2 l2)
    (speedlimit s2 l3)
    (slow ego)
    (leftlighton ego)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
