# The packing tree shared by every shoe type (paper: "Packing task planner").
# Each shoe type's file (sports.yaml, ...) includes this library and sets its parameters.
# Format: docs/trees.md. Conditions and skills name registered checks/skills (trees/registry.py).
version: 1
description: closed-loop packing of one pair, pre-placement and placement stages
subtrees:
  pack_pair:
    guard:
      name: Safety guard
      checks: [arm_mode_ok, devices_present]
      child:
        sequence:
          name: Pack a pair
          memory: true
          children:
            - failure_is_success:
                name: Loop ended
                child:
                  repeat:
                    name: Closed loop
                    child: {subtree: one_step}
            - selector:
                name: Outcome
                memory: true
                children:
                  - condition: {name: "Pair packed?", check: pair_packed}
                  - subtree: give_up_safely

  one_step:
    sequence:
      name: Perceive and act
      memory: true
      children:
        - perceive: {name: Perceive, timeout_s: 20.0}
        - assess: {name: Assess last step}
        - condition: {name: "Keep going?", check: keep_going}
        - failure_is_success:
            name: Judged at next perception
            child:
              selector:
                name: Next step
                memory: true
                children:
                  - subtree: recovery_stage
                  - subtree: separation_stage
                  - subtree: placement_stage
                  - subtree: pre_placement_stage
                  - sequence:
                      name: Cannot plan
                      memory: true
                      children:
                        - condition: {name: "No step applies?", check: no_step_applies}
                        - give_up: {name: Give up}

  recovery_stage:
    sequence:
      name: Misplaced shoe out of the box
      memory: true
      children:
        - condition: {name: "Box holds a misplaced shoe?", check: box_misplaced}
        - skill: {name: Take out, skill: take_out}

  separation_stage:
    sequence:
      name: Room to work (touching shoes apart)
      memory: true
      children:
        - condition: {name: "Shoe touching, or its roll blocked?", check: needs_room}
        - skill: {name: Separate, skill: separate}

  placement_stage:
    selector:
      name: Placement stage
      memory: true
      children:
        - sequence:
            name: First shoe (side, near P_B)
            memory: true
            children:
              - condition: {name: "Box empty?", check: box_empty}
              - condition: {name: "Pair placeable?", check: pair_placeable}
              - skill: {name: Place first, skill: place_first}
        - sequence:
            name: Second shoe on its side (near P_C)
            memory: true
            children:
              - condition: {name: "First shoe in box?", check: first_shoe_in_box}
              - condition: {name: "Inside+outside?", check: pairing_inside_outside}
              - skill: {name: Place second, skill: place_second}
        - sequence:
            name: Second shoe top, by contact (edge at P_C)
            memory: true
            children:
              - condition: {name: "First shoe in box?", check: first_shoe_in_box}
              - condition: {name: "Contact allowed?", check: contact_allowed}
              - condition: {name: "Table shoe top?", check: table_shoe_top}
              - skill: {name: Contact place, skill: contact_place}
        - sequence:
            name: First shoe top, by contact (edge at P_B)
            memory: true
            children:
              - condition: {name: "Box empty?", check: box_empty}
              - condition: {name: "First by contact?", check: first_by_contact}
              - condition: {name: "Top shoe on the table?", check: has_top_shoe}
              - skill: {name: Contact place first, skill: contact_place_first}

  pre_placement_stage:
    selector:
      name: Pre-placement stage
      memory: true
      children:
        - sequence:
            name: Bottom shoe to side
            memory: true
            children:
              - condition: {name: "Bottom shoe?", check: has_bottom_shoe}
              - skill: {name: Push, skill: push}
        - sequence:
            name: Top+top, one to side
            memory: true
            children:
              - condition: {name: "Both top?", check: both_top}
              - skill: {name: Topple top to side, skill: topple_top}
        - sequence:
            name: Without contact, top to side
            memory: true
            children:
              - condition: {name: "Contact not allowed?", check: contact_not_allowed}
              - condition: {name: "Top+side?", check: top_and_side}
              - skill: {name: Topple top to side, skill: topple_top}
        - sequence:
            name: Same sides, one to top
            memory: true
            children:
              - condition: {name: "Same sides?", check: same_side_pair}
              - skill: {name: Topple side to top, skill: topple_side}
