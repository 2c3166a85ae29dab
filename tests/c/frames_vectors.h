/**
 * @file frames_vectors.h
 * @brief Deterministic pseudo-random workout of csrc/mgw_frames.c, reduced to one digest per
 * message kind, so that the Cortex-M4 image (frames_m4_main.c under QEMU) and the host library
 * (tests/test_c_frames.py) can be compared without shipping the frames.
 */
#ifndef FRAMES_VECTORS_H
#define FRAMES_VECTORS_H

#include <stdint.h>

/** Kinds 1..FRAMES_VECTOR_KINDS: the MGW_MSG_* kinds 1..9 (7: ModalResultA and B through
 *  mgw_pack_modal_result, 8: through the per-message functions), 10 = E2E checker, 11 = CRCs. */
#define FRAMES_VECTOR_KINDS 11

/**
 * @brief FNV-1a digest of `n` pack and unpack rounds of one message kind: inputs, statuses,
 * frame bytes and unpacked values (as bit patterns), from the xorshift32 stream `seed`.
 * @return the digest; 0 for an unknown kind
 */
uint32_t frames_vector_digest(int kind, uint32_t n, uint32_t seed);

#endif /* FRAMES_VECTORS_H */
