; Getting ready to turn left in a school zone (low speed limit everywhere): end in the
; left lane with the left signal on.
(define (problem lane-change-school-zone)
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
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l1)
    (leftlighton ego)))
  (:metric minimize (total-cost)))
