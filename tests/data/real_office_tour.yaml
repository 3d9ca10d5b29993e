# Place changes a person sees along a real office tour, labelled by eye (issue #22).
# Data: ../shared/data/real-office (Pepper robot head camera keyframes, 320x240 RGB; qcr/pepper_navigation).
# The tour chains the loop's paths in driving order; its keyframes are each path's files in name order.
# Tour index = position in that chained list (0-based). A span runs from its start index to the next span's
# start index - 1 (the last span to the end of the tour). Labelled from contact sheets before any segmentation
# was run on this tour; `place` names what a person sees, so the tour's end (back at node 0) shares a name with
# its start.
paths: [Edge_01, Edge_12, Edge_23, Edge_34, Edge_45, Edge_56, Edge_60]
frames: 162
spans:
  - {start: 0, path: Edge_01, file: img_00001.jpg, place: pod-corridor,
     description: "long corridor, glass offices on the left, a row of blue booth pods on the right"}
  - {start: 16, path: Edge_01, file: img_00108.jpg, place: robot-lab-front,
     description: "pods end; open view of a lab with a yellow robot arm, grey shelving on the left"}
  - {start: 22, path: Edge_12, file: img_00645.jpg, place: charge-wall-corridor,
     description: "glass-walled corridor with a yellow stripe, white wall with a yellow charging-station sign"}
  - {start: 30, path: Edge_12, file: img_00942.jpg, place: column-booth-area,
     description: "corridor opens: black column, blue booth sofa, glass offices with a car poster, people"}
  - {start: 46, path: Edge_23, file: img_00117.jpg, place: robot-lounge,
     description: "lounge: dark sofa, wall TV, plant, 'robot lounge' lettering, charging-station sign"}
  - {start: 60, path: Edge_23, file: img_00315.jpg, place: dark-door-turn,
     description: "turn past a dark door; glass room with a small yellow wooden table, sunlit floor"}
  - {start: 68, path: Edge_23, file: img_00383.jpg, place: bin-column-sofas,
     description: "blue bin and dark column, olive sofas beside open-plan desks with people"}
  - {start: 78, path: Edge_34, file: img_01571.jpg, place: stripe-booth-corridor,
     description: "corridor of glass offices with a yellow 'S111x' stripe, blue booth seats on the left, posters"}
  - {start: 97, path: Edge_45, file: img_01054.jpg, place: charge-lab-corridor,
     description: "booth corridor beside glass labs, yellow charging-station sign, yellow chair"}
  - {start: 109, path: Edge_45, file: img_01132.jpg, place: window-partitions,
     description: "open side along a window wall, white partitions between desks"}
  - {start: 131, path: Edge_56, file: img_00515.jpg, place: yellow-desks,
     description: "open-plan desks with yellow pedestals, close by"}
  - {start: 144, path: Edge_56, file: img_00671.jpg, place: glass-room-s1160,
     description: "glass meeting room S1160 with chairs, blue partition, then corridor with yellow crates"}
  - {start: 159, path: Edge_60, file: img_00808.jpg, place: pod-corridor,
     description: "back in the pod corridor (blue booth pods on the right)"}
