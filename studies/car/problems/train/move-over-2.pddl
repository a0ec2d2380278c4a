; Move-over and back: a police car is parked on the right lane l2 at s2; the car passes
; it in the left lane and returns to l2.
(define (problem move-over-2)
  (:domain car)
  (:objects
    ego police - car
    l1 l2 - lane
    s0 s1 s2 s3 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (leftof l1 l2)
    (policecar police)
    (at police s2 l2)
    (occupied s2 l2)
    (hazard s1 l2)
    (besideemergency s2 l1)
    (= (total-cost) 0))
  (:goal (and
    (at ego s3 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
