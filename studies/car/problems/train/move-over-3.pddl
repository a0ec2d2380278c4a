; Passing a police car parked on the rightmost lane l3 while driving in the middle lane.
(define (problem move-over-3)
  (:domain car)
  (:objects
    ego police - car
    l1 l2 l3 - lane
    s0 s1 s2 s3 s4 - segment)
  (:init
    (autonomous ego)
    (at ego s0 l2)
    (next s0 s1)
    (next s1 s2)
    (next s2 s3)
    (next s3 s4)
    (leftof l1 l2)
    (leftof l2 l3)
    (policecar police)
    (at police s2 l3)
    (occupied s2 l3)
    (hazard s1 l3)
    (besideemergency s2 l2)
    (= (total-cost) 0))
  (:goal (and
    (at ego s4 l2)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
