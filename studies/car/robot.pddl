; M_R: the autonomous car as its planner models itself (Kulkarni et al., AAMAS 2019, Section 4.1).
;
; The road is a grid of cells (segment, lane): segments run in the driving direction (next),
; lanes side by side (leftof ?l1 ?l2: l1 is directly left of l2). Only the autonomous car acts;
; the other cars (human drivers, a parked police car) stand still and block the cells they occupy.
; Problems name the straight-road lanes l1 (leftmost), l2, l3 and the segments s0, s1, ...; at a
; four-way stop the car comes up lane south-in to the stop line and crosses to segment x1 of
; north-out (straight), west-out (left) or east-out (right), while the other cars wait at the
; stop lines of north-in, east-in and west-in; a car with priority crosses at the tick
; (crossesat c t) names, and the clock advances one tick per wait.
;
; What the robot does that people do not expect, and the paper's questionnaire probes:
; - it may move along (accelerate, slowdown) while half-way through a lane change (it sets its
;   signals only while centred in a lane, and halts only where halting is allowed);
; - it never needs a turn signal, not for a lane change nor for a turn at a four-way stop;
; - it changes lanes at full speed and drives past pedestrians and parked vehicles at full speed;
; - at a four-way stop it always waits three times (waiting1..3) before crossing, even when it is
;   its turn. It also knows the explicable way, crossing as soon as every car with priority has
;   gone (the *onturn actions), but rates it dearer: two definitions of each crossing action,
;   the explicable one with the higher cost, as the paper describes.
(define (domain car)
  (:requirements :strips :typing :negative-preconditions :action-costs)
  (:types car lane segment tick)
  (:predicates
    (autonomous ?x - car)                       ; the car the planner drives (static)
    (policecar ?x - car)                        ; an emergency vehicle (static, for display)
    (at ?x - car ?s - segment ?l - lane)
    (next ?s1 ?s2 - segment)                    ; s2 follows s1 in the driving direction
    (leftof ?l1 ?l2 - lane)                     ; l1 is the lane directly left of l2
    (occupied ?s - segment ?l - lane)           ; a stationary vehicle or the end of a lane
    (hazard ?s - segment ?l - lane)             ; a pedestrian, or a parked vehicle just ahead
    (pedestrian ?s - segment ?l - lane)         ; a pedestrian at the kerb (static, for display)
    (besideemergency ?s - segment ?l - lane)    ; the cell beside a parked emergency vehicle
    (speedlimit ?s - segment ?l - lane)         ; a low speed limit: the car may only slow down here
    (parkingspot ?s - segment ?l - lane)        ; a free parking space (static, for display)
    (stopallowed ?s - segment ?l - lane)        ; the car may come to a halt here (stop line, parking space)
    (leftlighton ?x - car)
    (rightlighton ?x - car)
    (squeezingleft ?x - car)                    ; first third of a lane change to the left
    (squeezingleft2 ?x - car)                   ; second third
    (squeezingright ?x - car)
    (squeezingright2 ?x - car)
    (slow ?x - car)                             ; driving below the limit (or stopped)
    (stopped ?x - car)
    (stopsign ?s - segment ?l - lane)           ; the stop line of a four-way stop
    (straight ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane)   ; across the intersection
    (leftturn ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane)
    (rightturn ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane)
    (waiting1 ?x - car)
    (waiting2 ?x - car)
    (waiting3 ?x - car)
    (clock ?t - tick)                           ; time at the four-way stop
    (nexttick ?t1 ?t2 - tick)
    (clearedfor ?x - car ?t - tick)             ; from tick t on, every car with priority over x has crossed
    (crossesat ?c - car ?t - tick))             ; car c (with priority) crosses at tick t (static, for display)
  (:functions
    (total-cost) - number)

  (:action accelerate
    :parameters (?x - car ?l - lane ?from ?to - segment)
    :precondition
      (and (autonomous ?x)
           (at ?x ?from ?l)
           (next ?from ?to)
           (not (occupied ?to ?l))
           (not (speedlimit ?to ?l)))
    :effect
      (and (at ?x ?to ?l)
           (not (at ?x ?from ?l))
           (not (slow ?x))
           (not (stopped ?x))
           (increase (total-cost) 1)))

  (:action slowdown
    :parameters (?x - car ?l - lane ?from ?to - segment)
    :precondition
      (and (autonomous ?x)
           (at ?x ?from ?l)
           (next ?from ?to)
           (not (occupied ?to ?l)))
    :effect
      (and (at ?x ?to ?l)
           (slow ?x)
           (not (at ?x ?from ?l))
           (not (stopped ?x))
           (increase (total-cost) 2)))

  (:action decelerate
    :parameters (?x - car ?s - segment ?l - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?l)
           (stopallowed ?s ?l)
           (not (stopped ?x)))
    :effect
      (and (stopped ?x)
           (slow ?x)
           (increase (total-cost) 1)))

  (:action leftsqueeze1
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?to ?from)
           (not (stopped ?x))
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (squeezingleft ?x)
           (increase (total-cost) 1)))

  (:action leftsqueeze2
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?to ?from)
           (squeezingleft ?x)
           (not (occupied ?s ?to)))
    :effect
      (and (squeezingleft2 ?x)
           (not (squeezingleft ?x))
           (increase (total-cost) 1)))

  (:action leftsqueeze3
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?to ?from)
           (squeezingleft2 ?x)
           (not (occupied ?s ?to)))
    :effect
      (and (at ?x ?s ?to)
           (not (at ?x ?s ?from))
           (not (squeezingleft2 ?x))
           (increase (total-cost) 1)))

  (:action rightsqueeze1
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?from ?to)
           (not (stopped ?x))
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (squeezingright ?x)
           (increase (total-cost) 1)))

  (:action rightsqueeze2
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?from ?to)
           (squeezingright ?x)
           (not (occupied ?s ?to)))
    :effect
      (and (squeezingright2 ?x)
           (not (squeezingright ?x))
           (increase (total-cost) 1)))

  (:action rightsqueeze3
    :parameters (?x - car ?s - segment ?from ?to - lane)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?from)
           (leftof ?from ?to)
           (squeezingright2 ?x)
           (not (occupied ?s ?to)))
    :effect
      (and (at ?x ?s ?to)
           (not (at ?x ?s ?from))
           (not (squeezingright2 ?x))
           (increase (total-cost) 1)))

  (:action leftlighton
    :parameters (?x - car)
    :precondition
      (and (autonomous ?x)
           (not (leftlighton ?x))
           (not (rightlighton ?x))
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (leftlighton ?x)
           (increase (total-cost) 1)))

  (:action leftlightoff
    :parameters (?x - car)
    :precondition
      (and (autonomous ?x)
           (leftlighton ?x)
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (not (leftlighton ?x))
           (increase (total-cost) 1)))

  (:action rightlighton
    :parameters (?x - car)
    :precondition
      (and (autonomous ?x)
           (not (leftlighton ?x))
           (not (rightlighton ?x))
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (rightlighton ?x)
           (increase (total-cost) 1)))

  (:action rightlightoff
    :parameters (?x - car)
    :precondition
      (and (autonomous ?x)
           (rightlighton ?x)
           (not (squeezingleft ?x))
           (not (squeezingleft2 ?x))
           (not (squeezingright ?x))
           (not (squeezingright2 ?x)))
    :effect
      (and (not (rightlighton ?x))
           (increase (total-cost) 1)))

  (:action waitatstopsign1
    :parameters (?x - car ?s - segment ?l - lane ?t1 ?t2 - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?l)
           (stopsign ?s ?l)
           (stopped ?x)
           (clock ?t1)
           (nexttick ?t1 ?t2)
           (not (waiting1 ?x))
           (not (waiting2 ?x))
           (not (waiting3 ?x)))
    :effect
      (and (waiting1 ?x)
           (clock ?t2)
           (not (clock ?t1))
           (increase (total-cost) 1)))

  (:action waitatstopsign2
    :parameters (?x - car ?s - segment ?l - lane ?t1 ?t2 - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?l)
           (stopsign ?s ?l)
           (stopped ?x)
           (clock ?t1)
           (nexttick ?t1 ?t2)
           (waiting1 ?x))
    :effect
      (and (waiting2 ?x)
           (clock ?t2)
           (not (waiting1 ?x))
           (not (clock ?t1))
           (increase (total-cost) 1)))

  (:action waitatstopsign3
    :parameters (?x - car ?s - segment ?l - lane ?t1 ?t2 - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s ?l)
           (stopsign ?s ?l)
           (stopped ?x)
           (clock ?t1)
           (nexttick ?t1 ?t2)
           (waiting2 ?x))
    :effect
      (and (waiting3 ?x)
           (clock ?t2)
           (not (waiting2 ?x))
           (not (clock ?t1))
           (increase (total-cost) 1)))

  (:action atstopsignaccelerate
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (waiting3 ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (straight ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 1)))

  (:action atstopsignleft
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (waiting3 ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (leftturn ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 1)))

  (:action atstopsignright
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (waiting3 ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (rightturn ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 1)))

  ; The explicable crossings: go as soon as it is the car's turn, without the three waits.
  (:action atstopsignaccelerateonturn
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (straight ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting1 ?x))
           (not (waiting2 ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 5)))

  (:action atstopsignleftonturn
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (leftturn ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting1 ?x))
           (not (waiting2 ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 5)))

  (:action atstopsignrightonturn
    :parameters (?x - car ?s1 - segment ?l1 - lane ?s2 - segment ?l2 - lane ?t - tick)
    :precondition
      (and (autonomous ?x)
           (at ?x ?s1 ?l1)
           (stopsign ?s1 ?l1)
           (stopped ?x)
           (clock ?t)
           (clearedfor ?x ?t)
           (rightturn ?s1 ?l1 ?s2 ?l2)
           (not (occupied ?s2 ?l2)))
    :effect
      (and (at ?x ?s2 ?l2)
           (not (at ?x ?s1 ?l1))
           (not (stopped ?x))
           (not (slow ?x))
           (not (waiting1 ?x))
           (not (waiting2 ?x))
           (not (waiting3 ?x))
           (increase (total-cost) 5)))
)
