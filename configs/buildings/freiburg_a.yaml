# The room types of Freiburg's part A, for `label.building: freiburg_a` (its labs/freiburg_a.yaml sets it). COLD
# names corridor, printer area, kitchen, one- and two-person and large offices, stairs and bathroom there; the
# offices are one room type, their objects cannot tell them apart. Layout: label.rooms (configs/default.yaml).
rooms:
  - {name: corridor, also: [hallway, hall, passage], objects: [potted plant, bench, clock]}
  - {name: kitchen, also: [kitchenette, coffee kitchen, break room],
     objects: [refrigerator, microwave, oven, sink, toaster, cup, bottle],
     requires: [refrigerator, microwave, oven, toaster]}
  - {name: toilet, also: [bathroom, restroom, washroom, lavatory, WC], objects: [toilet, sink]}
  - {name: office, also: [study, workplace, desk], objects: [chair, laptop, tv, keyboard, mouse, book]}
  - {name: printer area, also: [printer, copy room, photocopier], objects: [book, clock, potted plant]}
  - {name: stairs, also: [staircase, stairway, steps], objects: [potted plant]}
