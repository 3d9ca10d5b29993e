# The room types of Saarbrücken's part A, for `label.building: saarbruecken_a` (its labs/saarbruecken_a.yaml sets
# it). COLD names corridor, printer area, one- and two-person offices, conference room, terminal room, robotics
# lab (its floor plan: LAB) and bathroom there. Layout: label.rooms (configs/default.yaml).
rooms:
  - {name: corridor, also: [hallway, hall, passage], objects: [potted plant, bench, clock]}
  - {name: toilet, also: [bathroom, restroom, washroom, lavatory, WC], objects: [toilet, sink]}
  - {name: office, also: [study, workplace, desk], objects: [chair, laptop, tv, keyboard, mouse, book]}
  - {name: conference room, also: [meeting room, boardroom, seminar room],
     objects: [chair, dining table, tv, laptop, bottle], requires: [dining table]}
  - {name: printer area, also: [printer, copy room, photocopier], objects: [book, clock, potted plant]}
  - {name: terminal room, also: [computer room, terminal], objects: [chair, tv, keyboard, mouse]}
  - {name: robotics lab, also: [robot lab, lab], objects: [chair, laptop, tv, keyboard, bottle]}
