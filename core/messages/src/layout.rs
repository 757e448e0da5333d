//! Payloads as bytes, for files that outlive the processes that wrote them (recorded runs).
//!
//! A recorded payload is the `#[repr(C)]` struct's bytes as they lay in shared memory. Reading
//! one back is sound only when the bytes are of this build's layout and every enum field holds
//! one of its declared discriminants (any bit pattern is a valid float, integer or
//! `FixedString` byte); [`PayloadLayout`] names the layout, [`RawPayload::check_enums`] checks
//! the discriminants.

use core::mem::{align_of, size_of};

use crate::ipc::Payload;

/// Bumped whenever a payload's fields change in a way size and alignment would not show
/// (fields reordered or retyped at the same size): a file of another version is refused.
pub const LAYOUT_VERSION: u32 = 1;

/// What a recorded payload's bytes are: the Rust type, its size, alignment and layout version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PayloadLayout {
    pub type_name: String,
    pub size: usize,
    pub align: usize,
    pub version: u32,
}

impl PayloadLayout {
    /// The layout of `T` in this build.
    pub fn of<T>() -> Self {
        Self {
            type_name: core::any::type_name::<T>().to_owned(),
            size: size_of::<T>(),
            align: align_of::<T>(),
            version: LAYOUT_VERSION,
        }
    }
}

impl core::fmt::Display for PayloadLayout {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} ({} bytes, align {}, layout version {})",
            self.type_name, self.size, self.align, self.version
        )
    }
}

/// Why bytes are not a payload of this build.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    #[error("{type_name}: {len} bytes, where this build's payload is {size}")]
    Size {
        type_name: &'static str,
        len: usize,
        size: usize,
    },
    #[error(
        "{type_name}: field {field} (byte {offset}) holds {value}, not a declared discriminant"
    )]
    Discriminant {
        type_name: &'static str,
        field: &'static str,
        offset: usize,
        value: u32,
    },
}

/// An enum of a payload: `#[repr(C)]`, so four bytes, with these discriminants.
pub trait PayloadEnum {
    const DISCRIMINANTS: &'static [u32];
}

/// A payload whose bytes can be read back from a file.
pub trait RawPayload: Payload + Sized {
    /// Checks every enum field of `bytes` (of `size_of::<Self>()`) against its discriminants.
    fn check_enums(bytes: &[u8]) -> Result<(), LayoutError>;
}

/// Checks the enum `E` at byte `offset` of a `T`'s bytes.
pub(crate) fn check_enum<T, E: PayloadEnum>(
    bytes: &[u8],
    offset: usize,
    field: &'static str,
) -> Result<(), LayoutError> {
    const { assert!(size_of::<E>() == 4) };
    let value = bytes
        .get(offset..offset + 4)
        .map(|b| u32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
        .ok_or(LayoutError::Size {
            type_name: core::any::type_name::<T>(),
            len: bytes.len(),
            size: size_of::<T>(),
        })?;
    if E::DISCRIMINANTS.contains(&value) {
        Ok(())
    } else {
        Err(LayoutError::Discriminant {
            type_name: core::any::type_name::<T>(),
            field,
            offset,
            value,
        })
    }
}

/// Implements [`PayloadEnum`] from the variants' discriminants.
macro_rules! payload_enum {
    ($($t:ty => [$($v:expr),* $(,)?]),* $(,)?) => {$(
        impl $crate::layout::PayloadEnum for $t {
            const DISCRIMINANTS: &'static [u32] = &[$($v as u32),*];
        }
    )*};
}
pub(crate) use payload_enum;

/// The bytes of a payload that lies in shared memory.
///
/// # Safety
/// `value` must live in memory every byte of which is initialised, padding included: a
/// received or loaned iceoryx2 sample (the mapping is plain bytes to this process, whatever a
/// publisher left between fields), or a box filled from bytes by [`boxed_from_bytes`].
pub unsafe fn shared_bytes<T>(value: &T) -> &[u8] {
    // SAFETY: `value` is a valid reference of `size_of::<T>()` bytes; the caller guarantees
    // that all of them are initialised.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

fn check<T: RawPayload>(bytes: &[u8]) -> Result<(), LayoutError> {
    if bytes.len() != size_of::<T>() {
        return Err(LayoutError::Size {
            type_name: core::any::type_name::<T>(),
            len: bytes.len(),
            size: size_of::<T>(),
        });
    }
    T::check_enums(bytes)
}

/// A heap copy of the payload `bytes` hold, after checking their size and enums.
pub fn boxed_from_bytes<T: RawPayload>(bytes: &[u8]) -> Result<Box<T>, LayoutError> {
    check::<T>(bytes)?;
    let mut slot = Box::<T>::new_uninit();
    // SAFETY: `bytes` is `size_of::<T>()` long and `slot` is that large and aligned; every
    // field of `T` is valid for any bit pattern but the enums, which were just checked.
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), slot.as_mut_ptr().cast::<u8>(), bytes.len());
        Ok(slot.assume_init())
    }
}

/// Overwrites `target` (a loaned sample) with the payload `bytes` hold, after checking them.
pub fn copy_from_bytes<T: RawPayload>(target: &mut T, bytes: &[u8]) -> Result<(), LayoutError> {
    check::<T>(bytes)?;
    // SAFETY: as in `boxed_from_bytes`; `target` is a valid, exclusive `T`.
    unsafe {
        core::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            (target as *mut T).cast::<u8>(),
            bytes.len(),
        );
    }
    Ok(())
}
