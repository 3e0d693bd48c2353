# A random object-level split, stratified by category: every category appears in every split.
name: random
by: object
fractions: {train: 0.64, val: 0.16, test: 0.2}
