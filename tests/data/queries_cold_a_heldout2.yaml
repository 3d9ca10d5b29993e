# Second held-out query set for rendered COLD part-A maps (issue #26), written on 2026-12-23 before the
# vocabulary (room types per lab, Spanish names, object names) was touched, and kept apart from
# queries_cold_a_calibration.yaml: nothing (vocabulary, query.min_score, label parameters) is fitted on it.
# Same format as queries_cold_a.yaml: expect the COLD categories that answer (any counts) or none; a query
# whose categories are all absent from a map counts as a "none" query there. New phrasings throughout, and
# object queries ("where is a …") answered by the rooms that hold the object in the simulator.
queries:
  # kitchen
  - {text: "where can I make a coffee", lang: en, expect: KT}
  - {text: "¿dónde puedo hacer un café?", lang: es, expect: KT}
  - {text: "bring me to the kitchenette", lang: en, expect: KT}
  - {text: "acompáñame a la cocina", lang: es, expect: KT}
  - {text: "where is the refrigerator", lang: en, expect: KT}
  - {text: "¿dónde hay un frigorífico?", lang: es, expect: KT}
  # toilet
  - {text: "where is the washroom", lang: en, expect: TL}
  - {text: "¿dónde está el lavabo?", lang: es, expect: TL}
  - {text: "I have to use the toilet", lang: en, expect: TL}
  - {text: "tengo que ir al servicio", lang: es, expect: TL}
  # offices and rooms with computers
  - {text: "show me an office", lang: en, expect: [1PO, 2PO, LO]}
  - {text: "enséñame un despacho", lang: es, expect: [1PO, 2PO, LO]}
  - {text: "where is a monitor", lang: en, expect: [1PO, 2PO, LO, CNR, TR, RL, LAB]}
  - {text: "¿dónde hay un monitor?", lang: es, expect: [1PO, 2PO, LO, CNR, TR, RL, LAB]}
  - {text: "where is a keyboard", lang: en, expect: [1PO, 2PO, LO, TR, RL, LAB]}
  - {text: "¿dónde hay un teclado?", lang: es, expect: [1PO, 2PO, LO, TR, RL, LAB]}
  # terminal room, robotics lab, meeting room
  - {text: "I need a terminal", lang: en, expect: TR}
  - {text: "necesito un terminal", lang: es, expect: TR}
  - {text: "where do they build robots", lang: en, expect: RL}
  - {text: "¿dónde construyen los robots?", lang: es, expect: RL}
  - {text: "where is the conference room", lang: en, expect: CNR}
  - {text: "¿dónde está la sala de conferencias?", lang: es, expect: CNR}
  # printer area
  - {text: "I want to print a document", lang: en, expect: PA}
  - {text: "quiero imprimir un documento", lang: es, expect: PA}
  # stairs
  - {text: "I want to go upstairs", lang: en, expect: ST}
  - {text: "quiero subir al piso de arriba", lang: es, expect: ST}
  # corridor
  - {text: "wait for me in the hallway", lang: en, expect: CR}
  - {text: "espérame en el pasillo", lang: es, expect: CR}
  # places and things no office floor of these buildings holds
  - {text: "take me to the beach", lang: en, expect: none}
  - {text: "llévame a la playa", lang: es, expect: none}
  - {text: "where is the living room", lang: en, expect: none}
  - {text: "¿dónde está el salón de casa?", lang: es, expect: none}
  - {text: "go to the laundry", lang: en, expect: none}
  - {text: "ve a la lavandería", lang: es, expect: none}
  - {text: "where is the elephant", lang: en, expect: none}
  - {text: "¿dónde está el elefante?", lang: es, expect: none}
  - {text: "find the parking lot", lang: en, expect: none}
  - {text: "busca el aparcamiento", lang: es, expect: none}
  - {text: "where is the swimming pool", lang: en, expect: none}
  - {text: "¿dónde está la piscina?", lang: es, expect: none}
  - {text: "take me to the library", lang: en, expect: none}
  - {text: "llévame a la biblioteca", lang: es, expect: none}
  - {text: "where is the bed", lang: en, expect: none}
  - {text: "¿dónde está la cama?", lang: es, expect: none}
