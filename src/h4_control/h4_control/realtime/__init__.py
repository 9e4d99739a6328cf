"""The periodic loop and the lockstep clock the real-time nodes run on."""
