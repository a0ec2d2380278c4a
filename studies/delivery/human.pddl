; M_H: what people expect of the Fetch delivery robot, written by the domain expert (the paper's
; delivery study has no questionnaire: "both the models were provided by the domain expert").
;
; Same places, items and actions as M_R (robot.pddl). One difference, in the costs: putting
; something on top of a fragile item (an electronic device, or a beverage cup) risks damage or a
; spill, so a stack costs that item's fragility instead of 1. Stacking a cup on a device, which is
; how the robot carries both in one trip, is thus dearer than a second trip, and the plans people
; expect deliver cups and devices separately. Sturdy parcels (fragility 1) stack freely.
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
           (increase (total-cost) (fragility ?under))))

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
