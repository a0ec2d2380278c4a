; A lane change already under way in a school zone (low speed limit everywhere): the car
; is slow, signalling left and a third of the way into the left lane l1.
(define (problem lane-change-underway)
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
    (speedlimit s1 l1)
    (speedlimit s1 l2)
    (speedlimit s2 l1)
    (speedlimit s2 l2)
    (speedlimit s3 l1)
    (speedlimit s3 l2)
    (slow ego)
    (squeezingleft ego)
    (leftlighton ego)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
