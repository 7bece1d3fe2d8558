# Held-out objects: no shape/colour combination here appears in train.yaml.
# Boxes and cylinders are at most 0.020 across the fingers (box half_y, radius), where the
# expert's first grasp always held (spheres held at 0.022 too): a held-out object must be one a
# demo can show in one grasp. The measurements are beside MAX_GRASP_HALF_WIDTH in envs/objects.py.
# The pink box was 0.022 until session 9.
- {name: white box,       shape: box,      size: [0.021, 0.019, 0.021], colour: white,  mass: 0.09}
- {name: pink box,        shape: box,      size: [0.018, 0.020, 0.019], colour: pink,   mass: 0.08}
- {name: blue cylinder,   shape: cylinder, size: [0.020, 0.024],        colour: blue,   mass: 0.10}
- {name: orange cylinder, shape: cylinder, size: [0.018, 0.020],        colour: orange, mass: 0.07}
- {name: green sphere,    shape: sphere,   size: [0.022],               colour: green,  mass: 0.07}
- {name: purple sphere,   shape: sphere,   size: [0.020],               colour: purple, mass: 0.06}
