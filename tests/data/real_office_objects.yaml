# Objects in view in real-office keyframes (../shared/data/real-office), labelled by eye before any detector
# ran on these images. Every 4th keyframe of every Edge_/Branch_ path (135 frames), viewed at full 320x240.
# objects: COCO classes clearly in view (an empty list: none). maybe: classes partly, far or ambiguously in
# view (a stool, a booth seat from behind, a wall screen that may be a window, a C-3PO cut-out): a detection
# of these is neither a false positive nor needed for recall. Keys: path folder/file inside real-office/.
frames:
  Branch_17a/img_03604.jpg: {objects: [potted plant]}
  Branch_17a/img_03621.jpg: {objects: []}
  Branch_17a/img_03642.jpg: {objects: []}
  Branch_17c/img_00152.jpg: {objects: []}
  Branch_17c/img_00183.jpg: {objects: []}
  Branch_17c/img_00213.jpg: {objects: [], maybe: [chair]}
  Branch_28a/img_04029.jpg: {objects: []}
  Branch_28a/img_04046.jpg: {objects: [person, chair], maybe: [dining table, couch]}
  Branch_28a/img_04066.jpg: {objects: [person, chair, tv, dining table], maybe: [couch]}
  Branch_28c/img_00995.jpg: {objects: []}
  Branch_28c/img_01016.jpg: {objects: [tv, chair, dining table], maybe: [couch, suitcase]}
  Branch_48a/img_01215.jpg: {objects: [], maybe: [dining table, tv]}
  Branch_48a/img_01245.jpg: {objects: [tv, bench], maybe: [potted plant, umbrella]}
  Branch_48a/img_01279.jpg: {objects: [tv], maybe: [potted plant, chair]}
  Branch_48c/img_01687.jpg: {objects: [tv, chair], maybe: [keyboard]}
  Branch_48c/img_01705.jpg: {objects: [tv, chair], maybe: [potted plant, suitcase, dining table]}
  Branch_57a/img_03045.jpg: {objects: [tv, potted plant], maybe: [keyboard]}
  Branch_57a/img_03066.jpg: {objects: [tv, potted plant]}
  Branch_57c/img_01158.jpg: {objects: [tv], maybe: [chair]}
  Branch_57c/img_01171.jpg: {objects: []}
  Branch_57c/img_01189.jpg: {objects: [tv], maybe: [potted plant]}
  Branch_71a/img_03090.jpg: {objects: [tv], maybe: [book]}
  Branch_71a/img_03124.jpg: {objects: [], maybe: [book]}
  Branch_71a/img_03145.jpg: {objects: [book]}
  Branch_71a/img_03170.jpg: {objects: [], maybe: [suitcase]}
  Branch_71c/img_01224.jpg: {objects: [tv], maybe: [book]}
  Branch_71c/img_01254.jpg: {objects: [], maybe: [book]}
  Branch_71c/img_01281.jpg: {objects: [], maybe: [person]}
  Branch_75a/img_00648.jpg: {objects: [], maybe: [chair, tv]}
  Branch_75a/img_00665.jpg: {objects: [couch], maybe: [chair, tv]}
  Branch_75a/img_00956.jpg: {objects: [], maybe: [potted plant, chair, tv]}
  Branch_75a/img_00976.jpg: {objects: []}
  Branch_75c/img_00220.jpg: {objects: [], maybe: [chair, tv]}
  Branch_75c/img_00246.jpg: {objects: [couch], maybe: [chair, tv]}
  Branch_75c/img_00269.jpg: {objects: [couch]}
  Branch_75c/img_00286.jpg: {objects: []}
  Branch_82a/img_00635.jpg: {objects: [tv, couch, potted plant]}
  Branch_82a/img_00670.jpg: {objects: [couch, potted plant]}
  Branch_82a/img_00704.jpg: {objects: [couch]}
  Branch_82a/img_00727.jpg: {objects: [], maybe: [tv]}
  Branch_82c/img_01726.jpg: {objects: [couch, potted plant]}
  Branch_82c/img_01754.jpg: {objects: [couch, potted plant]}
  Branch_82c/img_01775.jpg: {objects: [couch, person]}
  Branch_84a/img_04080.jpg: {objects: [tv, dining table, couch], maybe: [person, chair]}
  Branch_84a/img_04100.jpg: {objects: [couch], maybe: [chair, tv]}
  Branch_84a/img_04113.jpg: {objects: [], maybe: [couch]}
  Branch_84c/img_01030.jpg: {objects: [tv, dining table, couch], maybe: [chair, person]}
  Branch_84c/img_01046.jpg: {objects: [], maybe: [couch, chair]}
  Edge_01/img_00001.jpg: {objects: [], maybe: [couch, potted plant]}
  Edge_01/img_00032.jpg: {objects: [], maybe: [potted plant, couch]}
  Edge_01/img_00056.jpg: {objects: [], maybe: [potted plant, couch]}
  Edge_01/img_00086.jpg: {objects: [person, potted plant], maybe: [couch]}
  Edge_01/img_00108.jpg: {objects: [potted plant], maybe: [tv]}
  Edge_01/img_00135.jpg: {objects: [], maybe: [tv]}
  Edge_06/img_02185.jpg: {objects: [], maybe: [person]}
  Edge_10/img_03181.jpg: {objects: [], maybe: [couch]}
  Edge_10/img_03200.jpg: {objects: [], maybe: [person, couch]}
  Edge_10/img_03226.jpg: {objects: [], maybe: [person]}
  Edge_10/img_03246.jpg: {objects: []}
  Edge_12/img_00645.jpg: {objects: [], maybe: [potted plant]}
  Edge_12/img_00918.jpg: {objects: [], maybe: [tv]}
  Edge_12/img_00942.jpg: {objects: []}
  Edge_12/img_00965.jpg: {objects: [], maybe: [couch, potted plant]}
  Edge_12/img_00990.jpg: {objects: [], maybe: [couch, potted plant]}
  Edge_21/img_00734.jpg: {objects: [tv]}
  Edge_21/img_04908.jpg: {objects: []}
  Edge_21/img_04924.jpg: {objects: [person, potted plant], maybe: [book]}
  Edge_21/img_04943.jpg: {objects: [book]}
  Edge_21/img_04962.jpg: {objects: [], maybe: [person, couch]}
  Edge_23/img_00081.jpg: {objects: [person], maybe: [couch, potted plant]}
  Edge_23/img_00103.jpg: {objects: [person], maybe: [potted plant, chair, couch]}
  Edge_23/img_00120.jpg: {objects: [person, couch, tv, potted plant], maybe: [chair]}
  Edge_23/img_00241.jpg: {objects: [tv, potted plant, couch], maybe: [bench, dining table]}
  Edge_23/img_00278.jpg: {objects: [potted plant], maybe: [bench, dining table, tv]}
  Edge_23/img_00302.jpg: {objects: [], maybe: [tv]}
  Edge_23/img_00338.jpg: {objects: [], maybe: [dining table]}
  Edge_23/img_00372.jpg: {objects: [], maybe: [dining table, potted plant]}
  Edge_23/img_00398.jpg: {objects: [couch], maybe: [chair, potted plant, tv]}
  Edge_32/img_04211.jpg: {objects: [couch], maybe: [chair, bench, dining table]}
  Edge_32/img_04224.jpg: {objects: [], maybe: [bench, dining table]}
  Edge_32/img_04250.jpg: {objects: [couch], maybe: [person, chair, tv]}
  Edge_32/img_04272.jpg: {objects: [couch, person, potted plant], maybe: [chair, tv]}
  Edge_32/img_04296.jpg: {objects: [couch, person, potted plant], maybe: [tv, chair, suitcase]}
  Edge_32/img_04315.jpg: {objects: [couch, person, potted plant], maybe: [tv, chair, dining table]}
  Edge_32/img_04330.jpg: {objects: [couch, dining table], maybe: [potted plant, bench]}
  Edge_32/img_04346.jpg: {objects: [potted plant, couch]}
  Edge_32/img_04380.jpg: {objects: [], maybe: [couch]}
  Edge_32/img_04428.jpg: {objects: [], maybe: [couch]}
  Edge_32/img_04485.jpg: {objects: []}
  Edge_32/img_04535.jpg: {objects: []}
  Edge_34/img_01556.jpg: {objects: [person, chair, couch, tv]}
  Edge_34/img_01579.jpg: {objects: []}
  Edge_34/img_01604.jpg: {objects: [couch]}
  Edge_34/img_01631.jpg: {objects: [chair], maybe: [couch]}
  Edge_34/img_01655.jpg: {objects: [], maybe: [couch, book]}
  Edge_34/img_01676.jpg: {objects: [tv, chair], maybe: [dining table, couch]}
  Edge_43/img_03767.jpg: {objects: [couch]}
  Edge_43/img_03790.jpg: {objects: [], maybe: [couch]}
  Edge_43/img_03812.jpg: {objects: [couch]}
  Edge_43/img_03835.jpg: {objects: [couch, person], maybe: [chair, dining table, tv]}
  Edge_43/img_03857.jpg: {objects: [couch], maybe: [chair, dining table]}
  Edge_43/img_03877.jpg: {objects: [couch], maybe: [bench, dining table, tv]}
  Edge_45/img_01054.jpg: {objects: [], maybe: [couch]}
  Edge_45/img_01073.jpg: {objects: [person], maybe: [couch]}
  Edge_45/img_01093.jpg: {objects: [chair], maybe: [potted plant, couch]}
  Edge_45/img_01132.jpg: {objects: [], maybe: [couch, tv, chair, bench]}
  Edge_54/img_03415.jpg: {objects: [tv, potted plant], maybe: [keyboard, couch]}
  Edge_54/img_03439.jpg: {objects: [], maybe: [couch, potted plant]}
  Edge_54/img_03460.jpg: {objects: [couch, dining table]}
  Edge_54/img_03475.jpg: {objects: [], maybe: [couch]}
  Edge_54/img_03494.jpg: {objects: [], maybe: [couch]}
  Edge_56/img_00301.jpg: {objects: [], maybe: [chair, tv]}
  Edge_56/img_00329.jpg: {objects: [tv, chair], maybe: [person, backpack]}
  Edge_56/img_00356.jpg: {objects: [person, chair, tv]}
  Edge_56/img_00382.jpg: {objects: [], maybe: [tv, chair, person]}
  Edge_56/img_00409.jpg: {objects: [person, chair, tv], maybe: [backpack]}
  Edge_56/img_00524.jpg: {objects: [person, chair, tv], maybe: [keyboard, book, cup]}
  Edge_56/img_00567.jpg: {objects: [chair, tv], maybe: [bottle, backpack, keyboard]}
  Edge_56/img_00622.jpg: {objects: [chair, tv], maybe: [backpack]}
  Edge_56/img_00671.jpg: {objects: [tv, chair], maybe: [bottle, backpack]}
  Edge_60/img_00697.jpg: {objects: [chair], maybe: [tv, couch]}
  Edge_60/img_00733.jpg: {objects: [chair], maybe: [tv]}
  Edge_60/img_00768.jpg: {objects: [chair], maybe: [tv]}
  Edge_60/img_00808.jpg: {objects: [], maybe: [couch, potted plant]}
  Edge_65/img_01489.jpg: {objects: [chair], maybe: [tv, bottle, backpack]}
  Edge_65/img_01520.jpg: {objects: [], maybe: [backpack, tv, chair]}
  Edge_65/img_01576.jpg: {objects: [], maybe: [backpack, dining table]}
  Edge_65/img_01611.jpg: {objects: []}
  Edge_65/img_01629.jpg: {objects: []}
  Edge_65/img_01644.jpg: {objects: [], maybe: [tv]}
  Edge_65/img_01674.jpg: {objects: [], maybe: [person, tv]}
  Edge_65/img_01704.jpg: {objects: [tv], maybe: [handbag, suitcase, backpack, keyboard, chair]}
  Edge_65/img_01731.jpg: {objects: [], maybe: [backpack, potted plant, person]}
  Edge_65/img_01774.jpg: {objects: [potted plant, backpack], maybe: [person, chair, couch, tv, bottle]}
  Edge_65/img_02517.jpg: {objects: [potted plant, tv], maybe: [couch, chair]}
