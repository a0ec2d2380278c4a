; M_R: a Fetch delivery robot as its planner models itself (Kulkarni et al., AAMAS 2019, Section 4.2).
;
; The robot serves an office: it moves between locations (kitchen, reception, employee desk) and
; carries parcels, electronic devices and beverage cups on the tray mounted on its base. Its one
; arm picks up and puts down one item at a time and can stack an item on another. Every place (a
; counter, a desk, a coaster, the tray) holds one stack of items; the tray goes wherever the robot
; goes, so carrying several items at once means stacking them on the tray. The robot moves only
; with its gripper empty.
;
; The robot's costs are time: one unit per arm action, the distance for a move. It does not care
; what it stacks on what: to carry a device and a cup in one trip it puts the cup on the device.
; Every item has a fragility (how badly it suffers when something is put on top of it); M_R
; ignores it, the human model (human.pddl) does not.
(define (domain delivery)
  (:requirements :strips :typing :action-costs)
  (:types
    location place item - object
    parcel device cup - item)
  (:predicates
    (robotat ?l - location)
    (path ?from ?to - location)             ; the robot can drive from one to the other (static)
    (placeat ?p - place ?l - location)      ; a place reachable at a location; the tray at every one
    (tray ?p - place)                       ; the robot's tray (static, for display)
    (emptyplace ?p - place)
    (onplace ?i - item ?p - place)          ; i is the bottom item of the stack on p
    (inplace ?i - item ?p - place)          ; i is somewhere in the stack on p
    (on ?i1 ?i2 - item)                     ; i1 is directly on i2
    (clear ?i - item)                       ; nothing is on i (and it is not held)
    (holding ?i - item)
    (handempty))
  (:functions
    (total-cost) - number
    (distance ?from ?to - location) - number
    (fragility ?i - item) - number)

  (:action move
    :parameters (?from ?to - location)
    :precondition
      (and (robotat ?from)
           (path ?from ?to)
           (handempty))
    :effect
      (and (robotat ?to)
           (not (robotat ?from))
           (increase (total-cost) (distance ?from ?to))))

  (:action pickup
    :parameters (?i - item ?p - place ?l - location)
    :precondition
      (and (robotat ?l)
           (placeat ?p ?l)
           (onplace ?i ?p)
           (clear ?i)
           (handempty))
    :effect
      (and (holding ?i)
           (emptyplace ?p)
           (not (onplace ?i ?p))
           (not (inplace ?i ?p))
           (not (clear ?i))
           (not (handempty))
           (increase (total-cost) 1)))

  (:action putdown
    :parameters (?i - item ?p - place ?l - location)
    :precondition
      (and (robotat ?l)
           (placeat ?p ?l)
           (holding ?i)
           (emptyplace ?p))
    :effect
      (and (onplace ?i ?p)
           (inplace ?i ?p)
           (clear ?i)
           (handempty)
           (not (holding ?i))
           (not (emptyplace ?p))
           (increase (total-cost) 1)))

  (:action stack
    :parameters (?i - item ?under - item ?p - place ?l - location)
    :precondition
      (and (robotat ?l)
           (placeat ?p ?l)
           (holding ?i)
           (clear ?under)
           (inplace ?under ?p))
    :effect
      (and (on ?i ?under)
           (inplace ?i ?p)
           (clear ?i)
           (handempty)
           (not (holding ?i))
           (not (clear ?under))
           (increase (total-cost) 1)))

  (:action unstack
    :parameters (?i - item ?under - item ?p - place ?l - location)
    :precondition
      (and (robotat ?l)
           (placeat ?p ?l)
           (on ?i ?under)
           (clear ?i)
           (inplace ?i ?p)
           (handempty))
    :effect
      (and (holding ?i)
           (clear ?under)
           (not (on ?i ?under))
           (not (inplace ?i ?p))
           (not (clear ?i))
           (not (handempty))
           (increase (total-cost) 1)))
)
