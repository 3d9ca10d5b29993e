# Thesis per-lab values for Saarbrücken part A; layered over configs/default.yaml with --config saarbruecken_a.
segment:
  window: 30
  gamma: 0.5
  delta: 0.11
  # The thesis tuned a fixed delta per lab; the default adaptive rule needs none.
  valley_rule: fixed
graph:
  fusion_distance_m: 3.0
  rewire_distance_loop_m: 1.25
  rewire_distance_m: 1.0
  passing_close_m: 0.55
label:
  # The room types of Saarbrücken's part A (COLD: corridor, printer area, one- and two-person offices, conference
  # room, terminal room, robotics lab, bathroom).
  rooms:
    - {name: corridor, also: [hallway, hall, passage], objects: [potted plant, bench, clock]}
    - {name: toilet, also: [bathroom, restroom, washroom, lavatory, WC], objects: [toilet, sink]}
    - {name: office, also: [study, workplace, desk], objects: [chair, laptop, tv, keyboard, mouse, book]}
    - {name: conference room, also: [meeting room, boardroom, seminar room],
       objects: [chair, dining table, tv, laptop, bottle], requires: [dining table]}
    - {name: printer area, also: [printer, copy room, photocopier], objects: [book, clock, potted plant]}
    - {name: terminal room, also: [computer room, terminal], objects: [chair, tv, keyboard, mouse]}
    - {name: robotics lab, also: [robot lab], objects: [chair, laptop, tv, keyboard, bottle]}
