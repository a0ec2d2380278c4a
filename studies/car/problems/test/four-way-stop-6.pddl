; Four-way stop, turning left; one car (east) arrived earlier, one (north) later.
(define (problem four-way-stop-6)
  (:domain car)
  (:objects
    ego c1 c2 - car
    south-in north-in east-in west-in north-out east-out west-out - lane
    s0 s1 s2 x1 x2 - segment
    t0 t1 t2 t3 - tick)
  (:init
    (autonomous ego)
    (at ego s0 south-in)
    (next s0 s1)
    (next s1 s2)
    (next x1 x2)
    (stopsign s2 south-in)
    (stopallowed s2 south-in)
    (straight s2 south-in x1 north-out)
    (leftturn s2 south-in x1 west-out)
    (rightturn s2 south-in x1 east-out)
    (at c1 s2 east-in)
    (crossesat c1 t1)
    (at c2 s2 north-in)
    (clock t0)
    (nexttick t0 t1)
    (nexttick t1 t2)
    (nexttick t2 t3)
    (clearedfor ego t1)
    (clearedfor ego t2)
    (clearedfor ego t3)
    (= (total-cost) 0))
  (:goal (and
    (at ego x1 west-out)
    (not (leftlighton ego))
    (not (rightlighton ego))))
  (:metric minimize (total-cost)))
