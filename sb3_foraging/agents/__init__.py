"""Agents: the paper's features extractor and LSTM policy, the fast RecurrentPPO, the policy bank.

Public names: :class:`ForagingExtractor`, :class:`ForagingLstmPolicy`,
:class:`FastRecurrentDictRolloutBuffer`, :class:`ForagingRPPO`, :func:`check_agent_spaces`,
:class:`PolicyBank`.
"""

from sb3_foraging.agents.algorithm import ForagingRPPO, check_agent_spaces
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
    "check_agent_spaces",
]
