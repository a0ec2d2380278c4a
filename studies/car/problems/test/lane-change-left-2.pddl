; Lane change to the left behind a car driving in l1 at s1.
(define (problem lane-change-left-2)
  (:domain car)
  (:objects
    ego c1 - car
    l1 l2 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (at c1 s1 l1)
    (occupied s1 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
