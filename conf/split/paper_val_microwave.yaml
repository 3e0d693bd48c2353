# The paper's split with a category-held-out validation: microwaves train no net and are all
# val, so val measures what the test split asks for, generalisation to a new category (as well
# as to new objects: a fifth of each remaining training category is val, as in `paper`). The
# test categories are the paper's. Microwave was chosen before any run used it: a box with one
# front door opened by its handle, the kind of part the held-out ovens, dishwashers and doors
# have. The price: the nets train on three categories instead of four.
#   vitacman-assets split=paper_val_microwave
name: paper_val_microwave
by: category
train: [refrigerator, storage_furniture, trash_can]
val: [microwave]
test: [dishwasher, door, oven, table]
val_fraction: 0.2
