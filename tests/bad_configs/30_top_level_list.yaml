# expect: expected a mapping of keys
- robot: ur5
- tasks: []
