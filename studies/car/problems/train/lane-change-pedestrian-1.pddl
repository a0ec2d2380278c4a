; Lane change with a pedestrian standing at the right kerb of lane l2 at s2.
(define (problem lane-change-pedestrian-1)
  (:domain car)
  (:objects
    ego - car
    l1 l2 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (pedestrian s2 l2)
    (hazard s2 l2)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
