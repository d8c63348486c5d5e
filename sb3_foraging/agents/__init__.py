"""Agents: the paper's features extractor and LSTM policy, the fast RecurrentPPO, the policy bank.

Public names: :class:`ForagingExtractor`, :class:`ForagingLstmPolicy`,
:class:`FastRecurrentDictRolloutBuffer`, :class:`ForagingRPPO`, :func:`load_agent`,
:class:`PolicyBank`.
"""

from sb3_foraging.agents.algorithm import ForagingRPPO, load_agent
from sb3_foraging.agents.bank import PolicyBank
from sb3_foraging.agents.buffer import FastRecurrentDictRolloutBuffer
from sb3_foraging.agents.extractor import ForagingExtractor
from sb3_foraging.agents.policy import ForagingLstmPolicy

__all__ = [
    "FastRecurrentDictRolloutBuffer",
    "ForagingExtractor",
    "ForagingLstmPolicy",
    "ForagingRPPO",
    "PolicyBank",
    "load_agent",
]
