//! Settings with a fixed set of named values (the detector, the line choice, the triangulation…): the
//! names files and the command line use for them, and a line of help for each, defined once beside the
//! type so that the library, the site files and the command line agree.

/// A setting with a fixed set of named values.
pub trait Choice: Copy + Eq + Sized + 'static {
    /// Every value, in the order they are listed.
    const ALL: &'static [Self];
    /// The value's name (lower case, words joined by `-`).
    fn name(self) -> &'static str;
    /// One line saying what the value does.
    fn help(self) -> &'static str;
    /// The value of a name, ignoring ASCII case.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.name().eq_ignore_ascii_case(name.trim()))
    }
}

/// A name that is none of a [`Choice`]'s values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{given}` is not one of {expected}")]
pub struct UnknownChoice {
    pub given: String,
    pub expected: String,
}

/// The [`Choice`] named `name`, or an error listing the names.
pub fn parse<T: Choice>(name: &str) -> Result<T, UnknownChoice> {
    T::from_name(name).ok_or_else(|| UnknownChoice {
        given: name.to_owned(),
        expected: T::ALL
            .iter()
            .map(|v| v.name())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// Implements [`Choice`], `Display` and `FromStr` for a field-less enum from `Variant => "name",
/// "help"` lines, in the order they are listed.
#[macro_export]
macro_rules! choice {
    ($ty:ty { $($variant:ident => $name:literal, $help:literal;)+ }) => {
        impl $crate::choice::Choice for $ty {
            const ALL: &'static [Self] = &[$(<$ty>::$variant),+];
            fn name(self) -> &'static str {
                match self { $(<$ty>::$variant => $name),+ }
            }
            fn help(self) -> &'static str {
                match self { $(<$ty>::$variant => $help),+ }
            }
        }
        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str($crate::choice::Choice::name(*self))
            }
        }
        impl ::std::str::FromStr for $ty {
            type Err = $crate::choice::UnknownChoice;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                $crate::choice::parse(s)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Side {
        Left,
        RightHand,
    }
    crate::choice!(Side {
        Left => "left", "the left one";
        RightHand => "right-hand", "the other one";
    });

    #[test]
    fn names_round_trip_and_unknown_names_list_the_choices() {
        for &s in Side::ALL {
            assert_eq!(s.to_string().parse::<Side>(), Ok(s));
        }
        assert_eq!("RIGHT-hand".parse::<Side>(), Ok(Side::RightHand));
        let err = "middle".parse::<Side>().unwrap_err();
        assert_eq!(err.to_string(), "`middle` is not one of left, right-hand");
        assert_eq!(Side::Left.help(), "the left one");
    }
}
