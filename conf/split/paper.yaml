# The paper's split (Dataset Preparation): by category. Microwaves, refrigerators, storage
# furniture and trash cans train; dishwashers, doors, ovens and tables are held out for testing.
# The training categories' objects are divided train/val 8:2 by object (the paper divides the
# training samples 8:2; dividing objects keeps views of one object out of both).
name: paper
by: category
train: [microwave, refrigerator, storage_furniture, trash_can]
test: [dishwasher, door, oven, table]
val_fraction: 0.2
