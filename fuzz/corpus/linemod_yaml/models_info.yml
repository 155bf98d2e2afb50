1:
  diameter: 14.142135623730951
  min_x: 0.0
  size_x: 10.0
  symmetries_discrete:
  - [0, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 0, 1]
  symmetries_continuous:
  - axis: [0, 0, 1]
    offset: [0, 0, 0]
