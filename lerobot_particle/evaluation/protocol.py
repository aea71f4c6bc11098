"""The evaluation protocol (thesis 5.2) as constants shared by ``grid-eval``, ``--env.type=pour``
and the robot-demonstration recorder, so that they cannot drift apart."""

#: Control steps (10 Hz) per trial: 20 s hold a retimed plan (~110 steps) and time for the grains to settle.
EPISODE_STEPS = 200
#: The full task's trial (gym_pour.tasks.FULL_EPISODE_STEPS: reach and grasp, pick, pour and place of
#: at least 100 steps each, set down, release, retreat).
FULL_EPISODE_STEPS = 420
#: "full": the arm grasps the bottle from the table, pours, puts it back (the headline); "lifted": the
#: bottle starts in the hand (thesis 5.2); a test keeps the list equal to gym_pour.tasks.PROTOCOLS.
PROTOCOLS = ("full", "lifted")
#: The bottle starts grasped and lifted this high (metres): where the human demonstrations' pour
#: phase starts (thesis 5.2 puts the bottle in the gripper by hand and evaluates the pour).
START_LIFT_M = 0.09
#: Thesis 5.6 evaluates the Kinova on the second row of the grid.
KINOVA_ROW2 = ("A2->B2", "A2->C2", "B2->A2", "B2->C2", "C2->A2", "C2->B2")
#: The arms the evaluation runs (gym_pour's robots; a test keeps the two lists equal).
ARMS = ("franka", "kinova", "ur5e")
#: The closed loop's rate in ``closed-loop-eval`` (Hz; the env acts at 10 Hz).
LOOP_REPLAN_HZ = 5.0
