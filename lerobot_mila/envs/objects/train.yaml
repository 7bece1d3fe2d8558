# Training objects (meta-training tasks). Each entry is one task.
# shape: box | cylinder | sphere; size in metres: box [half_x, half_y, half_z],
# cylinder [radius, half_height], sphere [radius]; colour as RGB in [0, 1]; mass in kg.
- {name: blue box,        shape: box,      size: [0.020, 0.020, 0.020], colour: blue,   mass: 0.08}
- {name: green box,       shape: box,      size: [0.018, 0.021, 0.022], colour: green,  mass: 0.10}
- {name: yellow box,      shape: box,      size: [0.022, 0.018, 0.018], colour: yellow, mass: 0.06}
- {name: orange box,      shape: box,      size: [0.019, 0.019, 0.026], colour: orange, mass: 0.12}
- {name: purple box,      shape: box,      size: [0.023, 0.021, 0.016], colour: purple, mass: 0.07}
- {name: cyan box,        shape: box,      size: [0.017, 0.017, 0.024], colour: cyan,   mass: 0.09}
- {name: green cylinder,  shape: cylinder, size: [0.020, 0.022],        colour: green,  mass: 0.08}
- {name: yellow cylinder, shape: cylinder, size: [0.018, 0.026],        colour: yellow, mass: 0.10}
- {name: purple cylinder, shape: cylinder, size: [0.022, 0.018],        colour: purple, mass: 0.07}
- {name: white cylinder,  shape: cylinder, size: [0.017, 0.024],        colour: white,  mass: 0.09}
- {name: pink cylinder,   shape: cylinder, size: [0.021, 0.020],        colour: pink,   mass: 0.11}
- {name: brown cylinder,  shape: cylinder, size: [0.019, 0.028],        colour: brown,  mass: 0.13}
- {name: blue sphere,     shape: sphere,   size: [0.022],               colour: blue,   mass: 0.06}
- {name: orange sphere,   shape: sphere,   size: [0.020],               colour: orange, mass: 0.05}
- {name: cyan sphere,     shape: sphere,   size: [0.0215],               colour: cyan,   mass: 0.08}
- {name: white sphere,    shape: sphere,   size: [0.021],               colour: white,  mass: 0.07}
- {name: pink sphere,     shape: sphere,   size: [0.0205],               colour: pink,   mass: 0.06}
- {name: brown sphere,    shape: sphere,   size: [0.019],               colour: brown,  mass: 0.09}
