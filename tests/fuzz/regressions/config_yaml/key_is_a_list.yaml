decode:
  [1, 2]: 3
