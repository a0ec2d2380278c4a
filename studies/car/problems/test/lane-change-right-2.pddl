; Lane change from the left lane l1 to the middle lane; a pedestrian stands at the left
; kerb at s1.
(define (problem lane-change-right-2)
  (:domain car)
  (:objects
    ego - car
    l1 l2 l3 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l1)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (leftof l2 l3)
    (pedestrian s1 l1)
    (hazard s1 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
