"""The source dissertation's EMU traction bond graph (built there in SYMBOLS), rebuilt.

``data/models/dissertation_emu.toml`` must reproduce the published structure: 29 states
(25 dynamic, 4 inert), state equations identical to the transcription of its appendix
state equations (with the algebraic-loop variables ID1-ID6 printed there, ID3 in its 51
terms) and to a compact equivalent form, the five parameter-free invariants those
equations imply and exactly five zero eigenvalues with trial parameter values, table
5.1's parameters and the seven effort sensors De1-De7 of its section 6.1 ARRs; it must run
and report the quantities of the source's figures 5.1-5.6 (chapter 5).

Names: the dissertation's ``motorel1_P15`` is our state ``motorel1.p_I15``, its
``motorel1_Q5`` our ``motorel1.q_C5``, its parameter ``gearbox1_K4`` our
``gearbox1.K4``; the top-level ``P14``/``M14`` are ``p_I14``/``M14``.  The one sign
difference: the bogie mass's bond points out of it, and the core writes an inertance's
momentum along its bond, so ``BOGIE11_P25 = -BOGIE11.p_I25`` (a change of sign of one
coordinate; the equations are otherwise identical).
"""

from __future__ import annotations

import random
import re

import numpy as np
import pytest
import sympy

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.simulate import simulate

MODEL = MODEL_DIR / "dissertation_emu.toml"
PREFIXES = ("motorel1", "motorme1", "gearbox1", "WHEEL11", "WHEEL12", "BOGIE11",
            "voltage1", "voltage2", "voltage3")

#: The 29 states of the source's appendix state equations, in the appendix's order.
STATES = (
    "P15", "P14", "WHEEL12_P16", "WHEEL12_Q15", "WHEEL11_P16", "WHEEL11_Q15", "BOGIE11_P25",
    "BOGIE11_P17", "BOGIE11_P5", "BOGIE11_Q21", "BOGIE11_Q11", "BOGIE11_Q8", "BOGIE11_Q3",
    "gearbox1_P19", "gearbox1_P15", "gearbox1_Q11", "gearbox1_Q4", "motorme1_P68",
    "motorme1_P57", "motorme1_P18", "motorme1_Q66", "motorme1_Q65", "motorel1_P57",
    "motorel1_P56", "motorel1_P15", "motorel1_P27", "motorel1_P23", "motorel1_Q40",
    "motorel1_Q5",
)
INERT = ("motorme1_Q66", "motorme1_Q65", "motorel1_P57", "motorel1_P56")

#: The five conserved quantities implied by the appendix state equations.
INVARIANTS = (
    "P14 - WHEEL11_P16",
    "P15 - WHEEL12_P16",
    "WHEEL11_TF*WHEEL11_P16 - WHEEL12_TF*WHEEL12_P16",
    "gearbox1_m*gearbox1_P19 - gearbox1_P15",
    "BOGIE11_tf2*BOGIE11_tf3*(BOGIE11_Q8 + BOGIE11_tf1*BOGIE11_Q3)"
    " - (BOGIE11_Q11 + BOGIE11_Q21/BOGIE11_tf4)",
)

#: A compact form equivalent to the appendix equations, with the prefixes written out.  ID3 and ID4
#: are implicit (the algebraic loop); they are solved from their two equations.
COMPACT_DEFS = (
    ("i1", "motorel1_P15/motorel1_M15"), ("i2", "motorel1_P27/motorel1_M27"),
    ("i3", "motorel1_P23/motorel1_M23"),
    ("ira", "motorme1_P57/motorme1_M57"), ("irb", "motorme1_P18/motorme1_M18"),
    ("MMFa", "motorel1_Ns*(i1 - motorel1_cos120*i2 - motorel1_cos240*i3)"),
    ("MMFb", "motorel1_Ns*(-motorel1_sin120*i2 + motorel1_sin240*i3)"),
    ("X5", "MMFa - motorel1_Nr*ira - motorel1_K5*motorel1_Q5"), ("phia", "X5/motorel1_R6"),
    ("X40", "MMFb - motorel1_Nr*irb - motorel1_K40*motorel1_Q40"),
    ("phib", "X40/motorel1_R11"),
    ("T", "motorme1_NrQ2*ira + motorme1_NrQ1*irb"),
    ("Fw11", "ID4 + WHEEL11_P16/WHEEL11_M16 + P14/M14"),
    ("Fw12", "ID3 + WHEEL12_P16/WHEEL12_M16 + P15/M15"),
    ("F", "Fw11/WHEEL11_TF + Fw12/WHEEL12_TF"),
    ("fin", "gearbox1_P15/gearbox1_M15 + (gearbox1_P19/gearbox1_M19 - F)/gearbox1_m"),
    ("ID5", "gearbox1_R12*F"), ("ID6", "gearbox1_R3*fin"),
    ("eg", "(T - gearbox1_K4*gearbox1_Q4 - ID6)/gearbox1_m"),
    ("eb", "BOGIE11_K8*BOGIE11_Q8/BOGIE11_tf2 + BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11"),
    ("E", "-gearbox1_K11*gearbox1_Q11 - ID5 - eg - eb"),
    ("W", "motorme1_P68/motorme1_M68 + T/motorme1_R70 + fin"),
    ("v", "F + BOGIE11_P25/BOGIE11_M25"),
)
COMPACT_LOOP = (
    "ID4 - (E/WHEEL11_TF - WHEEL11_K15*WHEEL11_Q15)/WHEEL11_R14",
    "ID3 - (E/WHEEL12_TF - WHEEL12_K15*WHEEL12_Q15)/WHEEL12_R14",
)
COMPACT_RATES = (
    ("motorel1_P15", "voltage1_SE1 - motorel1_R13*i1 - motorel1_Ns*phia"),
    ("motorel1_P27", "voltage2_SE1 - motorel1_R25*i2"
                     " + motorel1_Ns*(motorel1_cos120*phia + motorel1_sin120*phib)"),
    ("motorel1_P23", "voltage3_SE1 - motorel1_R22*i3"
                     " + motorel1_Ns*(motorel1_cos240*phia - motorel1_sin240*phib)"),
    ("motorel1_Q5", "phia"), ("motorel1_Q40", "phib"),
    ("motorme1_P57", "motorel1_Nr*phia - motorme1_R58*ira - motorme1_NrQ2*W"),
    ("motorme1_P18", "motorel1_Nr*phib - motorme1_R19*irb - motorme1_NrQ1*W"),
    ("motorme1_P68", "T"),
    ("gearbox1_Q4", "fin"), ("gearbox1_P15", "T - gearbox1_K4*gearbox1_Q4 - ID6"),
    ("gearbox1_P19", "eg"), ("gearbox1_Q11", "F"),
    ("WHEEL11_P16", "E/WHEEL11_TF"), ("P14", "E/WHEEL11_TF"),
    ("WHEEL12_P16", "E/WHEEL12_TF"), ("P15", "E/WHEEL12_TF"),
    ("WHEEL11_Q15", "ID4"), ("WHEEL12_Q15", "ID3"),
    ("BOGIE11_P25", "-eb"),
    ("BOGIE11_Q8", "v/BOGIE11_tf2 - BOGIE11_tf1*BOGIE11_P5/BOGIE11_M5"),
    ("BOGIE11_P5", "BOGIE11_tf1*BOGIE11_K8*BOGIE11_Q8 - BOGIE11_K3*BOGIE11_Q3"
                   " - BOGIE11_R4*BOGIE11_P5/BOGIE11_M5"),
    ("BOGIE11_Q3", "BOGIE11_P5/BOGIE11_M5"),
    ("BOGIE11_Q11", "BOGIE11_tf3*v - BOGIE11_P17/(BOGIE11_tf4*BOGIE11_M17)"),
    ("BOGIE11_P17", "BOGIE11_K11*BOGIE11_Q11/BOGIE11_tf4 - BOGIE11_R20*BOGIE11_P17/BOGIE11_M17"
                    " - BOGIE11_K21*BOGIE11_Q21"),
    ("BOGIE11_Q21", "BOGIE11_P17/BOGIE11_M17"),
    ("motorme1_Q65", "0"), ("motorme1_Q66", "0"), ("motorel1_P56", "0"), ("motorel1_P57", "0"),
)

#: The source's appendix: the 29 transcribed state equations (text-extraction errors
#: repaired; the last one, d(motorel1_Q5)/dt, lost in the surviving text, is inferred by
#: symmetry with d(motorel1_Q40)/dt).
EQ_5_1 = (
    (
        "d(P15)/dt = 1/WHEEL12_TF*(-gearbox1_K11*gearbox1_Q11 - ID5 - 1/gearbox1_m*(-ID6 - "
        "gearbox1_K4*gearbox1_Q4 + motorme1_NrQ2*motorme1_P57/motorme1_M57 + "
        "motorme1_NrQ1*motorme1_P18/motorme1_M18) - 1/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - "
        "BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11)"
    ),
    (
        "d(P14)/dt = 1/WHEEL11_TF*(-gearbox1_K11*gearbox1_Q11 - ID5 - 1/gearbox1_m*(-ID6 - "
        "gearbox1_K4*gearbox1_Q4 + motorme1_NrQ2*motorme1_P57/motorme1_M57 + "
        "motorme1_NrQ1*motorme1_P18/motorme1_M18) - 1/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - "
        "BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11)"
    ),
    (
        "d(WHEEL12_P16)/dt = 1/WHEEL12_TF*(-gearbox1_K11*gearbox1_Q11 - ID5 - "
        "1/gearbox1_m*(-ID6 - gearbox1_K4*gearbox1_Q4 + "
        "motorme1_NrQ2*motorme1_P57/motorme1_M57 + motorme1_NrQ1*motorme1_P18/motorme1_M18) -"
        " "
        "1/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11)"
    ),
    (
        "d(WHEEL12_Q15)/dt = ID3"
    ),
    (
        "d(WHEEL11_P16)/dt = 1/WHEEL11_TF*(-gearbox1_K11*gearbox1_Q11 - ID5 - "
        "1/gearbox1_m*(-ID6 - gearbox1_K4*gearbox1_Q4 + "
        "motorme1_NrQ2*motorme1_P57/motorme1_M57 + motorme1_NrQ1*motorme1_P18/motorme1_M18) -"
        " "
        "1/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11)"
    ),
    (
        "d(WHEEL11_Q15)/dt = ID4"
    ),
    (
        "d(BOGIE11_P25)/dt = -1/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - "
        "BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11"
    ),
    (
        "d(BOGIE11_P17)/dt = 1/BOGIE11_tf4*BOGIE11_K11*BOGIE11_Q11 - "
        "BOGIE11_R20*BOGIE11_P17/BOGIE11_M17 - BOGIE11_K21*BOGIE11_Q21"
    ),
    (
        "d(BOGIE11_P5)/dt = -BOGIE11_K3*BOGIE11_Q3 - BOGIE11_R4*BOGIE11_P5/BOGIE11_M5 + "
        "BOGIE11_tf1*BOGIE11_K8*BOGIE11_Q8"
    ),
    (
        "d(BOGIE11_Q21)/dt = BOGIE11_P17/BOGIE11_M17"
    ),
    (
        "d(BOGIE11_Q11)/dt = BOGIE11_tf3*(1/WHEEL11_TF*(ID4 + WHEEL11_P16/WHEEL11_M16 + "
        "P14/M14) + 1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + P15/M15) + "
        "BOGIE11_P25/BOGIE11_M25) - 1/BOGIE11_tf4*BOGIE11_P17/BOGIE11_M17"
    ),
    (
        "d(BOGIE11_Q8)/dt = -BOGIE11_tf1*BOGIE11_P5/BOGIE11_M5 + "
        "1/BOGIE11_tf2*(1/WHEEL11_TF*(ID4 + WHEEL11_P16/WHEEL11_M16 + P14/M14) + "
        "1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + P15/M15) + BOGIE11_P25/BOGIE11_M25)"
    ),
    (
        "d(BOGIE11_Q3)/dt = BOGIE11_P5/BOGIE11_M5"
    ),
    (
        "d(gearbox1_P19)/dt = 1/gearbox1_m*(-ID6 - gearbox1_K4*gearbox1_Q4 + "
        "motorme1_NrQ2*motorme1_P57/motorme1_M57 + motorme1_NrQ1*motorme1_P18/motorme1_M18)"
    ),
    (
        "d(gearbox1_P15)/dt = -ID6 - gearbox1_K4*gearbox1_Q4 + "
        "motorme1_NrQ2*motorme1_P57/motorme1_M57 + motorme1_NrQ1*motorme1_P18/motorme1_M18"
    ),
    (
        "d(gearbox1_Q11)/dt = 1/WHEEL11_TF*(ID4 + WHEEL11_P16/WHEEL11_M16 + P14/M14) + "
        "1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + P15/M15)"
    ),
    (
        "d(gearbox1_Q4)/dt = gearbox1_P15/gearbox1_M15 + 1/gearbox1_m*(-1/WHEEL11_TF*(ID4 + "
        "WHEEL11_P16/WHEEL11_M16 + P14/M14) - 1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + "
        "P15/M15) + gearbox1_P19/gearbox1_M19)"
    ),
    (
        "d(motorme1_P68)/dt = motorme1_NrQ2*motorme1_P57/motorme1_M57 + "
        "motorme1_NrQ1*motorme1_P18/motorme1_M18"
    ),
    (
        "d(motorme1_P57)/dt = -motorme1_R58*motorme1_P57/motorme1_M57 + "
        "motorel1_Nr/motorel1_R6*(-motorel1_cos120*motorel1_Ns*motorel1_P27/motorel1_M27 - "
        "motorel1_cos240*motorel1_Ns*motorel1_P23/motorel1_M23 + "
        "motorel1_Ns*motorel1_P15/motorel1_M15 - motorel1_Nr*motorme1_P57/motorme1_M57 - "
        "motorel1_K5*motorel1_Q5) - motorme1_NrQ2*(motorme1_P68/motorme1_M68 + "
        "gearbox1_P15/gearbox1_M15 + 1/gearbox1_m*(-1/WHEEL11_TF*(ID4 + "
        "WHEEL11_P16/WHEEL11_M16 + P14/M14) - 1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + "
        "P15/M15) + gearbox1_P19/gearbox1_M19) + "
        "1/motorme1_R70*(motorme1_NrQ2*motorme1_P57/motorme1_M57 + "
        "motorme1_NrQ1*motorme1_P18/motorme1_M18))"
    ),
    (
        "d(motorme1_P18)/dt = -motorme1_R19*motorme1_P18/motorme1_M18 + "
        "motorel1_Nr/motorel1_R11*(-motorel1_sin120*motorel1_Ns*motorel1_P27/motorel1_M27 + "
        "motorel1_sin240*motorel1_Ns*motorel1_P23/motorel1_M23 - motorel1_K40*motorel1_Q40 - "
        "motorel1_Nr*motorme1_P18/motorme1_M18) - motorme1_NrQ1*(motorme1_P68/motorme1_M68 + "
        "gearbox1_P15/gearbox1_M15 + 1/gearbox1_m*(-1/WHEEL11_TF*(ID4 + "
        "WHEEL11_P16/WHEEL11_M16 + P14/M14) - 1/WHEEL12_TF*(ID3 + WHEEL12_P16/WHEEL12_M16 + "
        "P15/M15) + gearbox1_P19/gearbox1_M19) + "
        "1/motorme1_R70*(motorme1_NrQ2*motorme1_P57/motorme1_M57 + "
        "motorme1_NrQ1*motorme1_P18/motorme1_M18))"
    ),
    (
        "d(motorme1_Q66)/dt = 0"
    ),
    (
        "d(motorme1_Q65)/dt = 0"
    ),
    (
        "d(motorel1_P57)/dt = 0"
    ),
    (
        "d(motorel1_P56)/dt = 0"
    ),
    (
        "d(motorel1_P15)/dt = "
        "-motorel1_Ns/motorel1_R6*(-motorel1_cos120*motorel1_Ns*motorel1_P27/motorel1_M27 - "
        "motorel1_cos240*motorel1_Ns*motorel1_P23/motorel1_M23 + "
        "motorel1_Ns*motorel1_P15/motorel1_M15 - motorel1_Nr*motorme1_P57/motorme1_M57 - "
        "motorel1_K5*motorel1_Q5) - motorel1_R13*motorel1_P15/motorel1_M15 + voltage1_SE1"
    ),
    (
        "d(motorel1_P27)/dt = "
        "-motorel1_Ns*(-motorel1_cos120/motorel1_R6*(-motorel1_cos120*motorel1_Ns*motorel1_P2"
        "7/motorel1_M27 "
        "- motorel1_cos240*motorel1_Ns*motorel1_P23/motorel1_M23 + "
        "motorel1_Ns*motorel1_P15/motorel1_M15 - motorel1_Nr*motorme1_P57/motorme1_M57 - "
        "motorel1_K5*motorel1_Q5) - "
        "motorel1_sin120/motorel1_R11*(-motorel1_sin120*motorel1_Ns*motorel1_P27/motorel1_M27"
        " "
        "+ motorel1_sin240*motorel1_Ns*motorel1_P23/motorel1_M23 - motorel1_K40*motorel1_Q40 "
        "- motorel1_Nr*motorme1_P18/motorme1_M18)) - motorel1_R25*motorel1_P27/motorel1_M27 +"
        " "
        "voltage2_SE1"
    ),
    (
        "d(motorel1_P23)/dt = "
        "-motorel1_Ns*(motorel1_sin240/motorel1_R11*(-motorel1_sin120*motorel1_Ns*motorel1_P2"
        "7/motorel1_M27 "
        "+ motorel1_sin240*motorel1_Ns*motorel1_P23/motorel1_M23 - motorel1_K40*motorel1_Q40 "
        "- motorel1_Nr*motorme1_P18/motorme1_M18) - "
        "motorel1_cos240/motorel1_R6*(-motorel1_cos120*motorel1_Ns*motorel1_P27/motorel1_M27 "
        "- motorel1_cos240*motorel1_Ns*motorel1_P23/motorel1_M23 + "
        "motorel1_Ns*motorel1_P15/motorel1_M15 - motorel1_Nr*motorme1_P57/motorme1_M57 - "
        "motorel1_K5*motorel1_Q5)) - motorel1_R22*motorel1_P23/motorel1_M23 + voltage3_SE1"
    ),
    (
        "d(motorel1_Q40)/dt = "
        "1/motorel1_R11*(-motorel1_sin120*motorel1_Ns*motorel1_P27/motorel1_M27 + "
        "motorel1_sin240*motorel1_Ns*motorel1_P23/motorel1_M23 - motorel1_K40*motorel1_Q40 - "
        "motorel1_Nr*motorme1_P18/motorme1_M18)"
    ),
    (
        "d(motorel1_Q5)/dt = "
        "1/motorel1_R6*(-motorel1_cos120*motorel1_Ns*motorel1_P27/motorel1_M27 - "
        "motorel1_cos240*motorel1_Ns*motorel1_P23/motorel1_M23 + "
        "motorel1_Ns*motorel1_P15/motorel1_M15 - motorel1_Nr*motorme1_P57/motorme1_M57 - "
        "motorel1_K5*motorel1_Q5)"
    ),
)

#: The source's appendix: ID1, ID2, ID4, ID5, ID6 and the 51 terms of ID3,
#: in evaluation order.
ID_DEFS = (
    ("ID1", (
        "1/(1 + 1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL11_TF + "
        "1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF)"
    )),
    ("ID2", (
        "1/( 1 - "
        "1/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbox1"
        "_R12/WHEEL12_TF "
        "- "
        "1/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbox1"
        "_m*gearbox1_R3/gearbox1_m/WHEEL12_TF "
        "+ 1/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL12_TF - "
        "1/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_R1"
        "4/WHEEL11_TF*gearbox1_R12/WHEEL12_TF "
        "- "
        "1/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_R1"
        "4/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF "
        "+ 1/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF )"
    )),
    ("ID3", " ".join((
        "- ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_K11*gearbox1_Q11",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbo"
        "x1_K11*gearbox1_Q11",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbo"
        "x1_R12/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbo"
        "x1_R12/WHEEL11_TF*P14/M14",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbo"
        "x1_R12/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*gearbo"
        "x1_R12/WHEEL12_TF*P15/M15",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3*gearbox1_P15/gearbox1_M15",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*P14/M14",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*P15/M15",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_R3/gearbox1_m*gearbox1_P19/gearbox1_M19",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*gearbox1_K4*gearbox1_Q4",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*motorme1_NrQ2*motorme1_P57/motorme1_M57",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/gearbo"
        "x1_m*motorme1_NrQ1*motorme1_P18/motorme1_M18",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF/BOGIE1"
        "1_tf2*BOGIE11_K8*BOGIE11_Q8",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14/WHEEL11_TF*BOGIE1"
        "1_tf3*BOGIE11_K11*BOGIE11_Q11",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*ID1/WHEEL11_R14*WHEEL11_K15*WHEEL"
        "11_Q15",
        "- ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16",
        "- ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL11_TF*P14/M14",
        "- ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16",
        "- ID2/WHEEL12_R14/WHEEL12_TF*gearbox1_R12/WHEEL12_TF*P15/M15",
        "+ ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3*gearbox1_P15/gearbox1_M15",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*gearbox1_K11*gearbox1_Q11",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*gearbox1_R12/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*gearbox1_R12/WHEEL11_TF*P14/M14",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*gearbox1_R12/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*gearbox1_R12/WHEEL12_TF*P15/M15",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3*gearbox1_P15/gearbox1_M15",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*P14/M14",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*P15/M15",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m*gearbox1_P19/gearbox1_M19",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*gearbox1_K4*gearbox1_Q4",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*motorme1_NrQ2*motorme1_P57/motorme1_M57",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/gearbox1_m*motorme1_NrQ1*motorme1_P18/motorme1_M18",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14/WHEEL11_TF*BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*ID1/WHEEL11_"
        "R14*WHEEL11_K15*WHEEL11_Q15",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*WHEEL11_P16/"
        "WHEEL11_M16",
        "- ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*P14/M14",
        "- "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*WHEEL12_P16/"
        "WHEEL12_M16",
        "- ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*P15/M15",
        "+ "
        "ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_R3/gearbox1_m*gearbox1_P19/gearbox1_M"
        "19",
        "+ ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*gearbox1_K4*gearbox1_Q4",
        "- ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*motorme1_NrQ2*motorme1_P57/motorme1_M57",
        "- ID2/WHEEL12_R14/WHEEL12_TF/gearbox1_m*motorme1_NrQ1*motorme1_P18/motorme1_M18",
        "- ID2/WHEEL12_R14/WHEEL12_TF/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8",
        "- ID2/WHEEL12_R14/WHEEL12_TF*BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11",
        "- ID2/WHEEL12_R14*WHEEL12_K15*WHEEL12_Q15",
    ))),
    ("ID4", (
        "-ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_K11*gearbox1_Q11 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL11_TF*P14/M14 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL12_TF*ID3 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*gearbox1_R12/WHEEL12_TF*P15/M15 + "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3*gearbox1_P15/gearbox1_M15 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*WHEEL11_P16/"
        "WHEEL11_M16 "
        "- ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL11_TF*P14/M14 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*ID3 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*WHEEL12_P16/"
        "WHEEL12_M16 "
        "- ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m/WHEEL12_TF*P15/M15 + "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_R3/gearbox1_m*gearbox1_P19/gearbox1_M"
        "19 "
        "+ ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*gearbox1_K4*gearbox1_Q4 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*motorme1_NrQ2*motorme1_P57/motorme1_M57 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/gearbox1_m*motorme1_NrQ1*motorme1_P18/motorme1_M18 - "
        "ID1/WHEEL11_R14/WHEEL11_TF/BOGIE11_tf2*BOGIE11_K8*BOGIE11_Q8 - "
        "ID1/WHEEL11_R14/WHEEL11_TF*BOGIE11_tf3*BOGIE11_K11*BOGIE11_Q11 - "
        "ID1/WHEEL11_R14*WHEEL11_K15*WHEEL11_Q15"
    )),
    ("ID5", (
        "gearbox1_R12/WHEEL11_TF*ID4 + gearbox1_R12/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16 + "
        "gearbox1_R12/WHEEL11_TF*P14/M14 + gearbox1_R12/WHEEL12_TF*ID3 + "
        "gearbox1_R12/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16 + gearbox1_R12/WHEEL12_TF*P15/M15"
    )),
    ("ID6", (
        "gearbox1_R3*gearbox1_P15/gearbox1_M15 - gearbox1_R3/gearbox1_m/WHEEL11_TF*ID4 - "
        "gearbox1_R3/gearbox1_m/WHEEL11_TF*WHEEL11_P16/WHEEL11_M16 - "
        "gearbox1_R3/gearbox1_m/WHEEL11_TF*P14/M14 - gearbox1_R3/gearbox1_m/WHEEL12_TF*ID3 - "
        "gearbox1_R3/gearbox1_m/WHEEL12_TF*WHEEL12_P16/WHEEL12_M16 - "
        "gearbox1_R3/gearbox1_m/WHEEL12_TF*P15/M15 + "
        "gearbox1_R3/gearbox1_m*gearbox1_P19/gearbox1_M19"
    )),
)

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _ours(name: str) -> tuple[str, int]:
    """Our symbol for a dissertation name, and the sign s with ours = s * theirs."""
    if name in ("P14", "P15"):
        return f"p_I{name[1:]}", 1
    if name in ("M14", "M15"):
        return name, 1
    for pre in PREFIXES:
        if name.startswith(pre + "_"):
            rest = name[len(pre) + 1:]
            m = re.fullmatch(r"([PQ])(\d+)", rest)
            if m:
                kind = "p_I" if m.group(1) == "P" else "q_C"
                return f"{pre}.{kind}{m.group(2)}", (-1 if name == "BOGIE11_P25" else 1)
            return f"{pre}.{rest}", 1
    raise KeyError(f"no counterpart for the dissertation's name {name!r}")


def _evaluate(text: str, values: dict[str, sympy.Expr]) -> sympy.Expr:
    """Evaluate transcribed text (trusted test data) with every name bound to a value."""
    local = {}
    for name in set(_IDENT.findall(text)):
        local[name] = values[name] if name in values else sympy.Symbol(name)
    return sympy.parse_expr(text.replace("^", "**"), local_dict=local)


def _their_values(text_names: set[str], ours: dict[sympy.Symbol, sympy.Rational]
                  ) -> dict[str, sympy.Expr]:
    out = {}
    for name in text_names:
        if re.fullmatch(r"ID\d|d|dt", name):
            continue
        our, sign = _ours(name)
        out[name] = sign * ours[sympy.Symbol(our)]
    return out


def _random_point(eqs, rng: random.Random) -> dict[sympy.Symbol, sympy.Rational]:
    return {s: sympy.Rational(rng.choice((-1, 1)) * rng.randint(1, 19), rng.randint(1, 11))
            for s in (*eqs.states, *eqs.params, *eqs.inputs)}


def _split(line: str) -> tuple[str, str]:
    lhs, _, rhs = line.partition(" = ")
    m = re.fullmatch(r"d\((\w+)\)/dt", lhs.strip())
    assert m, line
    return m.group(1), rhs


@pytest.fixture(scope="module")
def independent():
    """The model with the base motor capsule: one independent parameter per element.

    The derived capsule of Fig 4.9 ties M15 = M27 = M23 and K5 = K40; comparing with
    independent parameters checks that each element sits where the equations put it.
    """
    text = MODEL.read_text(encoding="utf-8")
    assert text.count('capsule = "diss_motorel"\n') == 1
    text = text.replace('capsule = "diss_motorel"\n', 'capsule = "diss_motorel_base"\n')
    bg = loads_model(text, name="dissertation_emu (independent element parameters)")
    return bg, derive_state_equations(bg, assign_causality(bg))


@pytest.fixture(scope="module")
def model():
    bg = load_model(MODEL)
    return bg, derive_state_equations(bg, assign_causality(bg))


def test_structure_29_states_25_dynamic(independent):
    """29 states, all in integral causality, 4 of them inert (source appendix).

    The inert states have a derivative identically zero and appear in no other equation;
    the remaining 25 are the dynamic states of the appendix.
    """
    bg, eqs = independent
    names = {x.name for x in eqs.states}
    assert len(eqs.states) == 29
    assert names == {_ours(s)[0] for s in STATES}
    assert eqs.derivative_storage == ()
    assert not eqs.unsolved_loops()
    rhs = eqs.equations()
    inert = {_ours(s)[0] for s in INERT}
    for name in inert:
        assert rhs[name] == 0
    used = set().union(*(r.free_symbols for r in rhs.values()))
    assert not used & {sympy.Symbol(n) for n in inert}
    assert len(names - inert) == 25


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_equations_match_transcription_5_1(independent, seed):
    """Identity with the transcribed appendix equations at random rational points.

    The source's appendix (29 equations), with ID1, ID2, ID4, ID5, ID6 as printed there
    and its 51-term ID3.  Exact rational arithmetic: a mismatch of
    any term, sign or element position shows as a nonzero difference.
    """
    _bg, eqs = independent
    point = _random_point(eqs, random.Random(seed))
    texts = [*(d for _, d in ID_DEFS), *(line for line in EQ_5_1)]
    names = set().union(*(_IDENT.findall(t) for t in texts))
    values: dict[str, sympy.Expr] = _their_values(names, point)
    for name, text in ID_DEFS:
        values[name] = _evaluate(text, values)
    ours = eqs.equations()
    seen = set()
    for line in EQ_5_1:
        state, rhs = _split(line)
        theirs = _evaluate(rhs, values)
        our, sign = _ours(state)
        mine = ours[our].xreplace(point)
        assert sympy.simplify(mine - sign * theirs) == 0, state
        seen.add(state)
    assert seen == set(STATES)


@pytest.mark.parametrize("seed", [4, 5])
def test_equations_match_compact_form_5_2(independent, seed):
    """Identity with the compact equivalent form (loop solved directly)."""
    _bg, eqs = independent
    point = _random_point(eqs, random.Random(seed))
    texts = [d for _, d in COMPACT_DEFS] + list(COMPACT_LOOP) + [r for _, r in COMPACT_RATES]
    local = {n for n, _ in COMPACT_DEFS} | {"ID3", "ID4"}
    names = set().union(*(_IDENT.findall(t) for t in texts)) - local
    values: dict[str, sympy.Expr] = _their_values(names, point)
    id3, id4 = sympy.symbols("ID3 ID4")
    values.update({"ID3": id3, "ID4": id4})
    for name, text in COMPACT_DEFS:
        values[name] = _evaluate(text, values)
    sol = sympy.solve([_evaluate(t, values) for t in COMPACT_LOOP], [id3, id4], dict=True)
    assert len(sol) == 1
    ours = eqs.equations()
    for state, rhs in COMPACT_RATES:
        theirs = _evaluate(rhs, values).xreplace(sol[0])
        our, sign = _ours(state)
        assert sympy.simplify(ours[our].xreplace(point) - sign * theirs) == 0, state


@pytest.mark.parametrize("seed", [6, 7])
def test_five_invariants_symbolic(independent, seed):
    """The five conserved quantities of the appendix equations have zero derivative.

    d/dt I = grad(I) . f(x) vanishes at random rational points for every parameter value.
    """
    _bg, eqs = independent
    point = _random_point(eqs, random.Random(seed))
    rhs = eqs.equations()
    for text in INVARIANTS:
        names = set(_IDENT.findall(text))
        expr = _evaluate(text, {n: _ours(n)[1] * sympy.Symbol(_ours(n)[0]) for n in names})
        rate = sum(sympy.diff(expr, x) * rhs[x.name] for x in eqs.states)
        assert sympy.simplify(rate.xreplace(point)) == 0, text


def test_five_zero_eigenvalues(model):
    """With trial parameters the 25 dynamic states have rank 20 (five invariants).

    The trial values: table 5.1 where given, unlisted resistances 0.3, all else 1.

    The model is linear with constant coefficients; its Jacobian, restricted to the 25
    dynamic states, has exactly five zero eigenvalues: the five invariants.  The rank is
    computed exactly, in rational arithmetic (numerically the fifth zero singular value,
    about 1e-11, is not far enough below the slow core modes, about 3e-5).
    """
    _bg, eqs = model
    values = {s: sympy.Rational(repr(v)) for s, v in zip(eqs.params, eqs.param_values,
                                                          strict=True)}
    values.update({u: 0 for u in eqs.inputs})
    inert = {_ours(s)[0] for s in INERT}
    dynamic = [x for x in eqs.states if x.name not in inert]
    rhs = sympy.Matrix([eqs.equations()[x.name].xreplace(values) for x in dynamic])
    a = rhs.jacobian(sympy.Matrix(dynamic))
    assert a.shape == (25, 25)
    assert a.rank() == 20


def test_parameters_and_sensors(model):
    """Table 5.1 parameters and the seven effort detectors (source section 6.1)."""
    bg, eqs = model
    p = eqs.param_dict()
    table = {
        "voltage1.V": 240.0, "voltage2.V": 240.0, "voltage3.V": 240.0,
        "motorel1.R13": 0.3, "motorel1.R25": 0.3, "motorel1.R22": 0.3,
        "motorme1.R58": 0.25, "motorme1.R19": 0.25,
        "motorel1.Kcore": 0.092, "motorme1.M68": 0.091,
        "motorel1.Numberofstatorcoils": 200.0, "motorel1.Numberofrotorcoils": 1.0,
        "gearbox1.m": 7.2, "WHEEL11.TF": 0.45, "WHEEL12.TF": 0.45,
        "WHEEL11.M16": 800.0, "WHEEL12.M16": 800.0, "BOGIE11.M25": 100.0,
    }
    for name, value in table.items():
        assert p[name] == pytest.approx(value), name
    unlisted_r = [n for n in p if re.search(r"\.R\d+$", n) and n not in table]
    assert unlisted_r and all(p[n] < 0.5 for n in unlisted_r)
    for name, par in bg.parameters.items():
        assert par.unit and par.component and par.tolerance is not None, name
    sensors = {n: s for n, s in bg.sensors.items() if s.diagnostic}
    assert sorted(sensors) == [f"De{k}" for k in range(1, 8)]
    assert all(s.kind.value == "De" for s in sensors.values())
    # De1-De3 read the supply voltages, De6 the motor torque, De7 the wheel force.
    for k in (1, 2, 3):
        i = eqs.outputs.index(f"De{k}")
        assert eqs.out[i, 0] == sympy.Symbol(f"voltage{k}.SE1")


def _settling_time(t: np.ndarray, y: np.ndarray, band: float = 0.02) -> float:
    """Last time the signal is farther than ``band`` of its largest excursion from its end value."""
    final = y[-1]
    outside = np.nonzero(np.abs(y - final) > band * np.max(np.abs(y - final)))[0]
    return float(t[outside[-1]]) if outside.size else float(t[0])


def test_figures_5_1_to_5_6(model, tmp_path):
    """The quantities of the source's figures 5.1-5.6 (chapter 5).

    Trial simulation (trial values: table 5.1 where given, unlisted resistances 0.3, all
    else 1): zero initial state, Radau, 200 s.  Reported: motor shaft momentum
    (motorme1_P68), motor output torque (De6 = d(P68)/dt), force on the bogie, wheel
    momentum (WHEEL11_P16) and tractive force (De7 = d(WHEEL11_P16)/dt), the last two
    overlaid.  As a first trial run found with these values, the mechanical states settle
    (2 %) in tens of seconds, the wheel after the motor shaft, and the wheel effort starts with the
    opposite sign to the motor torque.  (With this criterion the motor shaft momentum
    settles at about 46 s, the source's 46.02 s; the wheel momentum at about 48 s, the
    source's 70.12 s; the source's unlisted values are not known.)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _bg, eqs = model
    res = simulate(eqs, 200.0, n_points=4001, method="Radau", rtol=1e-8, atol=1e-10)
    assert res.success, res.message
    t = res.t
    p68, torque = res["motorme1.p_I68"], res["De6"]
    p16, force = res["WHEEL11.p_I16"], res["De7"]
    bogie = res["F_bogie"]
    for y in (p68, torque, p16, force, bogie):
        assert np.all(np.isfinite(y))
    # force = d(momentum)/dt holds exactly in the model (chapter 5 overlays the two)
    scale = np.max(np.abs(force))
    assert np.max(np.abs(np.gradient(p16, t) - force)[5:-5]) < 1e-2 * scale
    assert np.max(np.abs(np.gradient(p68, t) - torque)[5:-5]) < 1e-2 * np.max(np.abs(torque))
    t_motor = _settling_time(t, p68)
    t_wheel = _settling_time(t, p16)
    assert 20.0 < t_motor < 100.0
    assert 20.0 < t_wheel < 100.0
    assert t_wheel > t_motor
    k = np.argmax(np.abs(torque) > 1e-3 * np.max(np.abs(torque)))
    assert np.sign(force[k + 5]) == -np.sign(torque[k + 5])
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True, layout="constrained")
    panels = [
        (p68, "motor shaft momentum (N m s)", "Fig. 5.1"), (torque, "motor torque De6 (N m)",
                                                            "Fig. 5.2"),
        (bogie, "force on the bogie (N)", "Fig. 5.3"), (p16, "wheel momentum (N s)", "Fig. 5.4"),
        (force, "tractive force De7 (N)", "Fig. 5.5"),
    ]
    for ax, (y, label, title) in zip(axes.flat, panels, strict=False):
        ax.plot(t, y)
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
    ax = axes.flat[5]
    ax.plot(t, p16, label="wheel momentum (N s)")
    ax2 = ax.twinx()
    ax2.plot(t, force, color="C1", label="tractive force (N)")
    ax.set_title("Fig. 5.6: momentum and tractive force")
    ax.set_ylabel("wheel momentum (N s)")
    ax2.set_ylabel("tractive force (N)")
    for a in axes[-1]:
        a.set_xlabel("time (s)")
    out = tmp_path / "dissertation_figures.png"
    fig.savefig(out, dpi=80)
    plt.close(fig)
    assert out.stat().st_size > 10_000


def test_invariants_hold_along_a_trajectory(model):
    """The five invariants stay at their initial values in simulation (random start)."""
    _bg, eqs = model
    rng = np.random.default_rng(11)
    x0 = rng.normal(size=eqs.n_states)
    res = simulate(eqs, 50.0, n_points=501, x0=x0, method="Radau", rtol=1e-9, atol=1e-11)
    assert res.success, res.message
    p = eqs.param_dict()
    for text in INVARIANTS:
        names = set(_IDENT.findall(text))
        vals = {}
        for n in names:
            our, sign = _ours(n)
            vals[n] = sign * (res[our] if our in res.states else p[our])
        inv = eval(compile(text, "<invariant>", "eval"), {}, vals)  # trusted test text
        assert np.max(np.abs(inv - inv[0])) < 1e-6 * (1 + np.max(np.abs(inv))), text
