//! The panic hook of every fuzz binary. libfuzzer-sys makes every panic abort (a crash to
//! libFuzzer), even one the code catches; the Arrow reader catches the panics of arrow-ipc on
//! a corrupt file and reports the file as bad (navcal_io::observations::arrow), so while it
//! decodes, a panic is passed on to its `catch_unwind` instead.

pub fn install() {
    let abort = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !navcal_io::observations::arrow::decoding_file_bytes() {
            abort(info)
        }
    }));
}

/// The largest single allocation a target may make: libFuzzer's `-malloc_limit_mb` needs a
/// sanitizer's malloc hooks, which a `--sanitizer none` build has not, so the binaries enforce
/// the same limit themselves (an allocation above it is a crash, reported with its size).
const MALLOC_LIMIT_BYTES: usize = 1 << 30;

struct Limited;

// SAFETY: every call is forwarded unchanged to the system allocator, or aborts.
unsafe impl std::alloc::GlobalAlloc for Limited {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        check(layout.size());
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        check(layout.size());
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, size: usize) -> *mut u8 {
        check(size);
        unsafe { std::alloc::System.realloc(ptr, layout, size) }
    }
}

fn check(size: usize) {
    if size > MALLOC_LIMIT_BYTES {
        // No allocation here: the message goes out through the raw fd.
        let mut digits = [0u8; 20];
        let mut at = digits.len();
        let mut n = size;
        while n > 0 || at == digits.len() {
            at -= 1;
            digits[at] = b'0' + (n % 10) as u8;
            n /= 10;
        }
        for part in [
            &b"==navcal-fuzz== malloc limit exceeded: an allocation of "[..],
            &digits[at..],
            &b" bytes (limit 1024 MB)\n"[..],
        ] {
            // SAFETY: a valid buffer of that length.
            unsafe { libc_write(2, part.as_ptr(), part.len()) };
        }
        std::process::abort();
    }
}

extern "C" {
    #[link_name = "write"]
    fn libc_write(fd: i32, buf: *const u8, count: usize) -> isize;
}

#[global_allocator]
static ALLOCATOR: Limited = Limited;
