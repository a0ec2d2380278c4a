; Parking on the left at s3 of lane l1 (a low speed limit at s3), already slow and
; signalling left.
(define (problem park-left-4)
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
    (speedlimit s3 l1)
    (speedlimit s3 l2)
    (parkingspot s3 l1)
    (stopallowed s3 l1)
    (slow ego)
    (leftlighton ego)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (stopped ego)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
