//! The traversal stack of the BVH's one-ray traversal and of both packet traversals.

use std::mem::MaybeUninit;

/// Entries kept inline; a deeper tree spills the rest to the heap.
const INLINE: usize = 64;

/// A stack of 64 entries that spills to the heap beyond. Its slots are not initialised when
/// it is made (a packet's entries are large, and most rays and packets push few).
pub(crate) struct Stack<T: Copy> {
    inline: [MaybeUninit<T>; INLINE],
    len: usize,
    spill: Vec<T>,
}

impl<T: Copy> Stack<T> {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        Stack {
            inline: [const { MaybeUninit::uninit() }; INLINE],
            len: 0,
            spill: Vec::new(),
        }
    }

    #[inline(always)]
    pub(crate) fn push(&mut self, v: T) {
        if self.len < INLINE {
            self.inline[self.len].write(v);
            self.len += 1;
        } else {
            self.spill.push(v);
        }
    }

    #[inline(always)]
    pub(crate) fn pop(&mut self) -> Option<T> {
        if let Some(v) = self.spill.pop() {
            return Some(v);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: slots below `len` were written by `push`.
        Some(unsafe { self.inline[self.len].assume_init() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_reverse_order_past_the_inline_slots() {
        let mut s = Stack::new();
        for k in 0..100u32 {
            s.push(k);
        }
        for k in (0..100u32).rev() {
            assert_eq!(s.pop(), Some(k));
        }
        assert_eq!(s.pop(), None);
    }
}
