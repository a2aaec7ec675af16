# Trial plan over the object library: 8 object/task conditions x 3 repeats (24 trials).
# Run it: roboseg trials plans/library.yaml --out trials/library --unattended
# target = the part that counts as the right one for part success (a library part name).
seed: 0
conditions:
  - object: mug
    task: lift the mug by its handle
    target: mug handle
    repeats: 3
  - object: hammer
    task: hand the hammer to a person
    target: hammer head
    repeats: 3
  - object: watering_can
    task: pour water
    target: watering can handle
    repeats: 3
  - object: kitchen_knife
    task: hand the knife to a person
    target: knife blade
    repeats: 3
  - object: screwdriver
    task: tighten a screw with the screwdriver
    target: screwdriver handle
    repeats: 3
  - object: kettle
    task: pour tea from the kettle
    target: kettle handle
    repeats: 3
  - object: double_handle_pot
    task: carry the pot
    target: pot handle
    repeats: 3
  - object: bottle
    task: pick up the bottle
    target: bottle body
    repeats: 3
