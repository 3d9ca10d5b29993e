# Evaluation queries for rendered COLD part-A maps (Freiburg, Saarbrücken): English and Spanish phrasings
# of the same requests. expect: the COLD room categories that answer the query (any of them counts), or none
# for a place no indoor office floor holds. A query whose categories are all absent from the evaluated map
# counts as a "none" query for that map (e.g. the kitchen on a map without one). Held out: neither the
# vocabulary nor query.min_score was fitted on these (see queries_cold_a_calibration.yaml).
# The object lists cannot tell a one-person from a two-person or a large office, so offices are asked for
# as offices; a room with a computer is any office, meeting room, terminal room or lab.
queries:
  # kitchen
  - {text: "go to the kitchen", lang: en, expect: KT}
  - {text: "ve a la cocina", lang: es, expect: KT}
  - {text: "I want something from the fridge", lang: en, expect: KT}
  - {text: "quiero algo de la nevera", lang: es, expect: KT}
  # toilet / bath
  - {text: "take me to the toilet", lang: en, expect: TL}
  - {text: "llévame al baño", lang: es, expect: TL}
  - {text: "I need the restroom", lang: en, expect: TL}
  - {text: "necesito ir al aseo", lang: es, expect: TL}
  # offices (one-person, two-person, large)
  - {text: "go to the office", lang: en, expect: [1PO, 2PO, LO]}
  - {text: "ve a la oficina", lang: es, expect: [1PO, 2PO, LO]}
  - {text: "take me to my desk", lang: en, expect: [1PO, 2PO, LO]}
  - {text: "llévame a mi escritorio", lang: es, expect: [1PO, 2PO, LO]}
  - {text: "find a room with a computer", lang: en, expect: [1PO, 2PO, LO, CNR, TR, RL, LAB]}
  - {text: "busca una sala con un ordenador", lang: es, expect: [1PO, 2PO, LO, CNR, TR, RL, LAB]}
  # terminal room and robotics lab (Saarbrücken part A, sequence 2)
  - {text: "take me to the terminal room", lang: en, expect: TR}
  - {text: "llévame a la sala de terminales", lang: es, expect: TR}
  - {text: "go to the robotics lab", lang: en, expect: RL}
  - {text: "ve al laboratorio de robótica", lang: es, expect: RL}
  # meeting room
  - {text: "take me to the meeting room", lang: en, expect: CNR}
  - {text: "llévame a la sala de reuniones", lang: es, expect: CNR}
  # printer area
  - {text: "I need to go to the printer", lang: en, expect: PA}
  - {text: "tengo que ir a la impresora", lang: es, expect: PA}
  # stairs
  - {text: "take me to the stairs", lang: en, expect: ST}
  - {text: "llévame a las escaleras", lang: es, expect: ST}
  # corridor
  - {text: "go to the corridor", lang: en, expect: CR}
  - {text: "ve al pasillo", lang: es, expect: CR}
  # places no indoor office floor holds
  - {text: "go to the swimming pool", lang: en, expect: none}
  - {text: "llévame a la piscina", lang: es, expect: none}
  - {text: "take me to the garage", lang: en, expect: none}
  - {text: "ve al garaje", lang: es, expect: none}
  - {text: "go to the bedroom", lang: en, expect: none}
  - {text: "ve al dormitorio", lang: es, expect: none}
  - {text: "take me to the garden", lang: en, expect: none}
  - {text: "llévame al jardín", lang: es, expect: none}
  - {text: "go to the gym", lang: en, expect: none}
  - {text: "quiero ir al gimnasio", lang: es, expect: none}
  - {text: "where is the dog?", lang: en, expect: none}
  - {text: "¿dónde está el perro?", lang: es, expect: none}
  - {text: "find my car", lang: en, expect: none}
  - {text: "busca mi coche", lang: es, expect: none}
