; Move-over in a reduced-speed zone around a police car parked on l3 at s3; the car is
; already slow and signalling left.
(define (problem move-over-5)
  (:domain car)
  (:objects
    ego police - car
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
    (policecar police)
    (at police s3 l3)
    (occupied s3 l3)
    (hazard s2 l3)
    (besideemergency s3 l2)
    (speedlimit s2 l1)
    (speedlimit s2 l2)
    (speedlimit s2 l3)
    (speedlimit s3 l1)
    (speedlimit s3 l2)
    (speedlimit s3 l3)
    (slow ego)
    (leftlighton ego)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
