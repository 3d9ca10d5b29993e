# Thesis per-lab values for Freiburg part A; layered over configs/default.yaml with --config freiburg_a.
segment:
  window: 30
  gamma: 0.5
  delta: 0.11
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 3.5
  rewire_distance_loop_m: 3.0
  rewire_distance_m: 2.5
  passing_close_m: 0.7
label:
  # The room types of Freiburg's part A (COLD: corridor, printer area, kitchen, one- and two-person and large
  # offices, stairs, bathroom); the offices are one room type, their objects cannot tell them apart.
  rooms:
    - {name: corridor, also: [hallway, hall, passage], objects: [potted plant, bench, clock]}
    - {name: kitchen, also: [kitchenette, coffee kitchen, break room],
       objects: [refrigerator, microwave, oven, sink, toaster, cup, bottle],
       requires: [refrigerator, microwave, oven, toaster]}
    - {name: toilet, also: [bathroom, restroom, washroom, lavatory, WC], objects: [toilet, sink]}
    - {name: office, also: [study, workplace, desk], objects: [chair, laptop, tv, keyboard, mouse, book]}
    - {name: printer area, also: [printer, copy room, photocopier], objects: [book, clock, potted plant]}
    - {name: stairs, also: [staircase, stairway, steps], objects: [potted plant]}
